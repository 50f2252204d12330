//! The bench binaries' command lines: clap derive through
//! [`rrr_common::cli::parse`] (one line, exit 2), and the value rules every
//! bench flag is checked by.

pub use rrr_common::cli::{one_line, parse};

/// A value parser: a finite number in `[min, max]`.
pub fn number_in(min: f64, max: f64) -> impl Fn(&str) -> Result<f64, String> + Clone {
    move |s| {
        s.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && (min..=max).contains(x))
            .ok_or_else(|| format!("must be a number in [{min}, {max}]"))
    }
}

/// A value parser: an integer in `[min, max]`.
pub fn int_in<T: TryFrom<i64>>(min: i64, max: i64) -> impl Fn(&str) -> Result<T, String> + Clone {
    move |s| {
        s.parse::<i64>()
            .ok()
            .filter(|x| (min..=max).contains(x))
            .and_then(|x| T::try_from(x).ok())
            .ok_or_else(|| format!("must be an integer in [{min}, {max}]"))
    }
}

/// A value parser: an iceoryx2 service prefix of at most `max` characters
/// (it becomes service names, so the trio's character rule).
pub fn prefix_of(max: usize) -> impl Fn(&str) -> Result<String, String> + Clone {
    move |s| {
        let ok = (1..=max).contains(&s.len())
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./".contains(c));
        ok.then(|| s.to_string())
            .ok_or_else(|| format!("must be 1-{max} characters of [A-Za-z0-9-_./]"))
    }
}

/// A value parser: a file that exists.
pub fn existing_file(s: &str) -> Result<std::path::PathBuf, String> {
    let p = std::path::PathBuf::from(s);
    p.is_file()
        .then_some(p)
        .ok_or_else(|| "no such file".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    #[command(allow_negative_numbers = true)]
    struct T {
        #[arg(long, value_parser = number_in(1.0, 3600.0))]
        seconds: Option<f64>,
        #[arg(long, value_parser = int_in::<u32>(1, 100))]
        rounds: Option<u32>,
        #[arg(long, value_parser = ["same", "cross"])]
        placement: Option<String>,
        #[arg(long, value_parser = prefix_of(36))]
        prefix: Option<String>,
        #[arg(long)]
        role: String,
    }

    fn err(args: &[&str]) -> String {
        let argv = ["t", "--role", "x"].iter().chain(args);
        one_line(&T::try_parse_from(argv).unwrap_err())
    }

    #[test]
    fn clap_errors_are_one_line_naming_flag_value_and_rule() {
        for (args, want) in [
            (
                &["--seconds", "-1"][..],
                "--seconds -1: must be a number in [1, 3600]",
            ),
            (
                &["--rounds", "2.5"],
                "--rounds 2.5: must be an integer in [1, 100]",
            ),
            (
                &["--placement", "far"],
                "--placement far: must be same or cross",
            ),
            (
                &["--prefix", "a b"],
                "--prefix a b: must be 1-36 characters of [A-Za-z0-9-_./]",
            ),
            (&["--seconds"], "--seconds: needs a value"),
            (&["--fast"], "unknown argument '--fast' (see --help)"),
        ] {
            assert_eq!(err(args), want);
        }
        let missing = one_line(&T::try_parse_from(["t"]).unwrap_err());
        assert_eq!(missing, "--role: required");
    }
}
