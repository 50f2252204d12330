//! `rrr-lab msg-layout`: the wire layout of every message, so that a mirror
//! in another language (clients/python/rrr_msgs.py) is checked against the
//! compiler's own offsets instead of a hand-kept table.

use std::fmt::Write;

use rrr_common::cli::CmdResult;
use rrr_common::msg::{layouts, Layouts};

/// Print the layouts as JSON (`json`) or as a table.
pub fn main(json: bool) -> CmdResult {
    let l = layouts();
    if json {
        println!("{}", serde_json::to_string_pretty(&l).unwrap_or_default());
    } else {
        print!("{}", table(&l));
    }
    Ok(())
}

/// One block per message: its header line, then offset, size, kind and name
/// of each field; the constants last.
pub fn table(l: &Layouts) -> String {
    let mut t = format!("# message layout version {}\n", l.layout_version);
    for m in &l.messages {
        let _ = writeln!(
            t,
            "\n{}  type name {}  size {}  align {}",
            m.name,
            m.type_name.as_deref().unwrap_or("- (nested only)"),
            m.size,
            m.align
        );
        let _ = writeln!(t, "  {:>6} {:>5}  {:<16} name", "offset", "size", "kind");
        for f in &m.fields {
            let _ = writeln!(
                t,
                "  {:>6} {:>5}  {:<16} {}",
                f.offset, f.size, f.kind, f.name
            );
        }
    }
    let _ = writeln!(t, "\n# constants");
    for (name, v) in &l.constants {
        let _ = writeln!(t, "  {name:<24} {v:#x}");
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_lists_every_field() {
        let l = layouts();
        let t = table(&l);
        let fields: usize = l.messages.iter().map(|m| m.fields.len()).sum();
        let rows = t
            .lines()
            .filter(|r| {
                r.starts_with("  ") && r.trim_start().starts_with(|c: char| c.is_ascii_digit())
            })
            .count();
        assert_eq!(rows, fields, "{t}");
        assert!(
            t.contains("PlantTelemetry  type name rrr::PlantTelemetry/v"),
            "{t}"
        );
    }
}
