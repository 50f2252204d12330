//! The one reader of the runs' CSV files (trajectory.csv, timing.csv and the
//! lab's own tables): a header of names, then numeric rows, held column-major.
//! NaN and ±inf parse (ē is NaN where the controller never answered).

use std::collections::HashMap;
use std::path::Path;

/// A CSV file, column-major, its columns found by header name.
#[derive(Debug)]
pub struct Table {
    name: String,
    index: HashMap<String, usize>,
    cols: Vec<Vec<f64>>,
}

impl Table {
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// `name` (the file) prefixes every error, with the line number.
    pub fn parse(text: &str, name: &str) -> Result<Self, String> {
        let mut lines = text.lines();
        let header = lines.next().ok_or_else(|| format!("{name} is empty"))?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let mut cols = vec![Vec::new(); names.len()];
        for (n, line) in lines.enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != names.len() {
                return Err(format!(
                    "{name}:{}: {} fields, the header has {}",
                    n + 2,
                    fields.len(),
                    names.len()
                ));
            }
            for (col, f) in cols.iter_mut().zip(fields) {
                col.push(
                    f.trim()
                        .parse::<f64>()
                        .map_err(|_| format!("{name}:{}: '{f}' is not a number", n + 2))?,
                );
            }
        }
        let index = names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.to_string(), i))
            .collect();
        Ok(Self {
            name: name.into(),
            index,
            cols,
        })
    }

    pub fn rows(&self) -> usize {
        self.cols.first().map_or(0, Vec::len)
    }

    pub fn col(&self, name: &str) -> Result<&[f64], String> {
        self.index
            .get(name)
            .map(|&i| self.cols[i].as_slice())
            .ok_or_else(|| format!("{} has no column '{name}'", self.name))
    }

    /// Column `<group>_<joint+1>`.
    pub fn joint(&self, group: &str, joint: usize) -> Result<&[f64], String> {
        self.col(&format!("{group}_{}", joint + 1))
    }

    /// Columns `<group>_1..3`.
    pub fn joints(&self, group: &str) -> Result<[&[f64]; 3], String> {
        Ok([
            self.joint(group, 0)?,
            self.joint(group, 1)?,
            self.joint(group, 2)?,
        ])
    }
}

/// The k column (the first) of a trajectory.csv, read line by line: a file
/// that a crash cut mid-row still gives its whole rows' k.
pub fn k_column(text: &str) -> Vec<u64> {
    text.lines()
        .skip(1)
        .filter_map(|l| l.split(',').next()?.parse().ok())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_parses_nan_and_rejects_garbage() {
        let t = Table::parse("a,b\n1,NaN\n2,3.5\n", "x.csv").unwrap();
        assert_eq!(t.rows(), 2);
        assert!(t.col("b").unwrap()[0].is_nan());
        assert_eq!(t.col("b").unwrap()[1], 3.5);
        assert!(t.col("c").unwrap_err().contains("no column 'c'"));
        assert!(Table::parse("a,b\n1\n", "x.csv")
            .unwrap_err()
            .contains("x.csv:2"));
        assert!(Table::parse("a,b\n1,zz\n", "x.csv")
            .unwrap_err()
            .contains("'zz'"));
        assert!(Table::parse("", "x.csv").is_err());
        let j = Table::parse("q_1,q_2,q_3\n1,2,3\n", "j.csv").unwrap();
        assert_eq!(j.joints("q").unwrap()[2], &[3.0]);
        assert!(j.joint("q", 3).is_err());
    }
}
