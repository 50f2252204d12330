//! Python's formats: the script printed these values with Python, and
//! `py_g` names the bisection's directories (beta_<β>), so each must be
//! Python's to the byte.

/// Python's `{x:.{p}g}`: fixed for exponents −4 ≤ X < p, else scientific,
/// trailing zeros dropped.
pub(super) fn py_g(x: f64, p: usize) -> String {
    let sci = format!("{x:.*e}", p.max(1) - 1);
    let (mantissa, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if (-4..p as i32).contains(&exp) {
        let fixed = format!("{x:.*}", (p as i32 - 1 - exp).max(0) as usize);
        trim_zeros(&fixed).to_string()
    } else {
        format!("{}{}", trim_zeros(mantissa), py_exp(exp))
    }
}

fn trim_zeros(s: &str) -> &str {
    match s.contains('.') {
        true => s.trim_end_matches('0').trim_end_matches('.'),
        false => s,
    }
}

/// Python's exponent: `e+04`, `e-05`.
fn py_exp(exp: i32) -> String {
    format!("e{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs())
}

/// Python's `str(x)` of a float: the shortest repr, scientific below 1e-4 and from 1e16.
pub(super) fn py_str(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e16).contains(&x.abs()) {
        let s = format!("{x:e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        return format!("{m}{}", py_exp(e.parse().unwrap_or(0)));
    }
    format!("{x:?}")
}

/// Python's `str(round(x, 2))`.
pub(super) fn py_round2(x: f64) -> String {
    py_str(format!("{x:.2}").parse().unwrap_or(x))
}

pub(super) fn py_opt(x: Option<f64>) -> String {
    x.map_or("None".into(), py_str)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_are_pythons() {
        // f"{x:.4g}", as the script named the bisection's directories.
        for (x, want) in [
            (15.811388300841896, "15.81"),
            (2.23606797749979, "2.236"),
            (158.11388300841898, "158.1"),
            (1581.1388300841897, "1581"),
            (15811.388300841898, "1.581e+04"),
            (0.5, "0.5"),
            (5.0, "5"),
            (0.00012345678, "0.0001235"),
            (0.000012345678, "1.235e-05"),
            (9999.6, "1e+04"),
        ] {
            assert_eq!(py_g(x, 4), want, "{x}");
        }
        assert_eq!(py_g(22.36, 3), "22.4");
        assert_eq!(py_str(5.0), "5.0");
        assert_eq!(py_str(15.81), "15.81");
        assert_eq!(py_str(10000.0), "10000.0");
        assert_eq!(py_str(1e-5), "1e-05");
        assert_eq!(py_str(1.5e20), "1.5e+20");
        assert_eq!(py_round2(414.2135623730951), "414.21");
        assert_eq!(py_round2(414.2), "414.2");
        assert_eq!(py_opt(None), "None");
    }
}
