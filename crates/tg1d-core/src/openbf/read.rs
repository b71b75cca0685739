//! Reading openBF's YAML (docs/model.md §10): keys normalized and checked against the known
//! ones, numbers, integers and texts read as openBF reads them, every error naming the file, the
//! place and the key; and the inlet file.

use std::collections::BTreeMap;
use std::path::PathBuf;

use yaml_rust2::Yaml;

use super::{Ctx, Map, FLOW_SI_TO_CGS, UNMODELLED};
use crate::error::{Result, Tg1dError};

pub(super) fn normalize(key: &str) -> String {
    key.trim().replace([' ', '-'], "_")
}

pub(super) fn yaml_text(v: &Yaml) -> String {
    match v {
        Yaml::Real(s) | Yaml::String(s) => format!("{s:?}"),
        Yaml::Integer(i) => i.to_string(),
        Yaml::Boolean(b) => b.to_string(),
        Yaml::Null => "null (nothing)".into(),
        Yaml::Array(_) => "a list".into(),
        Yaml::Hash(_) => "a mapping".into(),
        _ => "an unreadable value".into(),
    }
}

impl<'a> Ctx<'a> {
    pub(super) fn note(&self, n: String) {
        self.notes.borrow_mut().push(n);
    }

    pub(super) fn err(&self, place: &str, key: &str, reason: impl std::fmt::Display) -> Tg1dError {
        let name = if key.is_empty() {
            "openBF model".to_string()
        } else {
            format!("openBF key {key}")
        };
        Tg1dError::input(name, format!("in {}, {place}: {reason}", self.file))
    }

    pub(super) fn map<'y>(
        &self,
        v: &'y Yaml,
        place: String,
        known: &[&str],
        unmodelled: bool,
    ) -> Result<Map<'y>> {
        let Yaml::Hash(h) = v else {
            return Err(self.err(
                &place,
                "",
                format!("must be a mapping of keys to values (got {})", yaml_text(v)),
            ));
        };
        let mut entries = BTreeMap::new();
        for (k, val) in h {
            let raw = match k {
                Yaml::String(s) | Yaml::Real(s) => s.clone(),
                Yaml::Integer(i) => i.to_string(),
                Yaml::Boolean(b) => b.to_string(),
                other => {
                    return Err(self.err(
                        &place,
                        "",
                        format!("has a key that is {}", yaml_text(other)),
                    ))
                }
            };
            let norm = normalize(&raw);
            if unmodelled {
                if let Some((_, what)) = UNMODELLED.iter().find(|(u, _)| *u == norm) {
                    if !is_default_of_unmodelled(&norm, val) {
                        return Err(self.err(
                            &place,
                            &raw,
                            format!(
                                "tg1d does not model {what} (`{raw}: {}`) -- remove the key \
                                 (or set it to false / 0) to run the model without it",
                                yaml_text(val)
                            ),
                        ));
                    }
                    continue;
                }
            }
            if !known.contains(&norm.as_str()) {
                return Err(self.err(
                    &place,
                    &raw,
                    format!(
                        "unknown key `{raw}` -- the keys known here are {} (spaces or `-` may stand for `_`)",
                        known.join(", ")
                    ),
                ));
            }
            if let Some((first, _)) = entries.get(&norm) {
                return Err(self.err(
                    &place,
                    &raw,
                    format!("`{raw}` repeats `{first}` (the same key) -- keep one of the two"),
                ));
            }
            entries.insert(norm, (raw, val));
        }
        Ok(Map { entries, place })
    }

    pub(super) fn get<'m, 'y>(&self, m: &'m Map<'y>, key: &str) -> Option<(&'m str, &'y Yaml)> {
        m.entries.get(key).map(|(raw, v)| (raw.as_str(), *v))
    }

    pub(super) fn num_opt(&self, m: &Map, key: &str) -> Result<Option<f64>> {
        let Some((raw, v)) = self.get(m, key) else {
            return Ok(None);
        };
        let x = match v {
            Yaml::Integer(i) => *i as f64,
            // a YAML 1.2 float, or a plain scalar a YAML 1.1 reader would keep as a string
            // (`500.0e3`, an exponent without a sign): openBF reads both as numbers
            Yaml::Real(s) | Yaml::String(s) => s.trim().parse::<f64>().map_err(|_| {
                self.err(
                    &m.place,
                    raw,
                    format!(
                        "must be a number (got {}) -- write e.g. 5.0e5",
                        yaml_text(v)
                    ),
                )
            })?,
            other => {
                return Err(self.err(
                    &m.place,
                    raw,
                    format!(
                        "must be a number (got {}) -- write e.g. 5.0e5",
                        yaml_text(other)
                    ),
                ))
            }
        };
        if !x.is_finite() {
            return Err(self.err(&m.place, raw, format!("must be finite (got {x})")));
        }
        Ok(Some(x))
    }

    pub(super) fn num(&self, m: &Map, key: &str, what: &str) -> Result<f64> {
        self.num_opt(m, key)?
            .ok_or_else(|| self.err(&m.place, key, format!("is missing -- give `{key}`, {what}")))
    }

    pub(super) fn positive(&self, m: &Map, key: &str, what: &str) -> Result<f64> {
        let x = self.num(m, key, what)?;
        if !(x > 0.0) {
            return Err(self.err(&m.place, key, format!("must be > 0 (got {x}): {what}")));
        }
        Ok(x)
    }

    pub(super) fn int_opt(&self, m: &Map, key: &str) -> Result<Option<i64>> {
        let Some((raw, v)) = self.get(m, key) else {
            return Ok(None);
        };
        let bad = || {
            self.err(
                &m.place,
                raw,
                format!("must be an integer (got {})", yaml_text(v)),
            )
        };
        match v {
            Yaml::Integer(i) => Ok(Some(*i)),
            Yaml::Real(s) | Yaml::String(s) => {
                let x: f64 = s.trim().parse().map_err(|_| bad())?;
                if x.fract() == 0.0 && x.abs() < 1e15 {
                    Ok(Some(x as i64))
                } else {
                    Err(bad())
                }
            }
            _ => Err(bad()),
        }
    }

    pub(super) fn string_opt(&self, m: &Map, key: &str) -> Result<Option<String>> {
        let Some((raw, v)) = self.get(m, key) else {
            return Ok(None);
        };
        match v {
            Yaml::String(s) | Yaml::Real(s) => Ok(Some(s.clone())),
            Yaml::Integer(i) => Ok(Some(i.to_string())),
            other => Err(self.err(
                &m.place,
                raw,
                format!("must be a text (got {})", yaml_text(other)),
            )),
        }
    }
}

/// `inlet_impedance_matching: false`, `initial_flow: 0`...:
/// the value that asks for nothing tg1d lacks.
fn is_default_of_unmodelled(key: &str, v: &Yaml) -> bool {
    match (key, v) {
        ("inlet_impedance_matching", Yaml::Boolean(false)) => true,
        ("initial_flow" | "initial_pressure", Yaml::Integer(0)) => true,
        ("initial_flow" | "initial_pressure", Yaml::Real(s)) => s.trim().parse::<f64>() == Ok(0.0),
        _ => false,
    }
}

/// Read a two-column inlet file `t Q` (SI), returning `t` (s) and `Q` (cm³/s), with the sample
/// `(0, Q_last)` put in front of a file that starts after 0 (module docs).
pub(super) type Samples = (Vec<f64>, Vec<f64>, Vec<String>);

pub(super) fn read_inlet(path: &PathBuf) -> std::result::Result<Samples, String> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        format!("cannot be read: {e} -- put the file next to the model, or fix its name")
    })?;
    let (mut t, mut q) = (Vec::new(), Vec::new());
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .collect();
        if cols.len() != 2 {
            return Err(format!(
                "line {} has {} columns ({line:?}) -- give two columns, t (s) and Q (m^3/s)",
                ln + 1,
                cols.len()
            ));
        }
        let parse = |s: &str| {
            s.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    format!(
                        "line {}: {s:?} is not a number -- give two numbers per line",
                        ln + 1
                    )
                })
        };
        t.push(parse(cols[0])?);
        q.push(parse(cols[1])? * FLOW_SI_TO_CGS);
    }
    if t.len() < 2 {
        return Err(format!(
            "has {} samples -- give at least two lines `t Q` (one cardiac cycle)",
            t.len()
        ));
    }
    let mut notes = Vec::new();
    if let Some(i) = (1..t.len()).find(|&i| !(t[i] > t[i - 1])) {
        // digitized curves come with a few samples out of order (openBF's own Circle of Willis
        // inlet has four): sorted by time, as the curve they sample; equal times are an error
        let first = (t[i - 1], t[i], i, i + 1);
        let mut pairs: Vec<(f64, f64)> = t.iter().copied().zip(q.iter().copied()).collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        if let Some(k) = (1..pairs.len()).find(|&k| pairs[k].0 == pairs[k - 1].0) {
            return Err(format!(
                "two samples at t = {} -- give each time once",
                pairs[k].0
            ));
        }
        let n_bad = (1..t.len()).filter(|&i| !(t[i] > t[i - 1])).count();
        notes.push(format!(
            "{} sample(s) out of time order (first t = {} then {}, lines {} and {}) were sorted by time",
            n_bad, first.0, first.1, first.2, first.3
        ));
        t = pairs.iter().map(|p| p.0).collect();
        q = pairs.iter().map(|p| p.1).collect();
    }
    if t[0] < 0.0 {
        return Err(format!(
            "starts at t = {} < 0 -- one cycle starts at t = 0",
            t[0]
        ));
    }
    if t[0] > 0.0 {
        let q_last = *q.last().unwrap();
        notes.push(format!(
            "starts at t = {} > 0: the sample (0, Q_last) was put in front",
            t[0]
        ));
        t.insert(0, 0.0);
        q.insert(0, q_last);
    }
    Ok((t, q, notes))
}
