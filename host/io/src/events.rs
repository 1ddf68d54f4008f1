//! The test-set events format, read and written (docs/science.md §4, data/README.md).
//!
//! One long CSV, SI units, one row per time step:
//!
//! ```text
//! event,step,t_s,gap_m,follower_speed_mps,relative_speed_mps,leader_speed_mps
//! 0,0,0.0,19.550180,8.594811,-2.475701,6.119110
//! ```
//!
//! The reader checks every row (complete, numeric, finite), that the rows of
//! one event are contiguous with consecutive steps, that `t_s` follows one
//! constant time step (inferred from the file), that speeds are non-negative
//! and plausible in m/s, and that `relative_speed = leader - follower`. Every
//! error names the file and the 1-based line, as a text editor shows it.

use std::collections::HashSet;
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

/// One car-following event at a fixed time step, SI units, in the test-set
/// layout: per step the gap, follower speed, relative speed
/// (`leader - follower`) and leader speed.
///
/// ```
/// let e = headway_io::events::Event {
///     id: "e1".into(), dt: 0.1,
///     gap_m: vec![10.0, 10.1], follower_speed_mps: vec![5.0, 5.0],
///     relative_speed_mps: vec![1.0, 1.0], leader_speed_mps: vec![6.0, 6.0],
/// };
/// assert_eq!(e.len(), 2);
/// assert!((e.duration_s() - 0.1).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Identifier (the `event` column; for the test set, 1..=403).
    pub id: String,
    /// Time step in seconds (0.1 for NGSIM).
    pub dt: f64,
    /// Bumper-to-bumper gap, m.
    pub gap_m: Vec<f64>,
    /// Follower (ego) speed, m/s.
    pub follower_speed_mps: Vec<f64>,
    /// Leader speed minus follower speed, m/s.
    pub relative_speed_mps: Vec<f64>,
    /// Leader speed, m/s.
    pub leader_speed_mps: Vec<f64>,
}

impl Event {
    /// Number of time steps.
    pub fn len(&self) -> usize {
        self.gap_m.len()
    }

    /// True when the event has no steps.
    pub fn is_empty(&self) -> bool {
        self.gap_m.is_empty()
    }

    /// Time from the first to the last step, s.
    pub fn duration_s(&self) -> f64 {
        self.len().saturating_sub(1) as f64 * self.dt
    }
}

/// The header of the events format, in order.
pub const COLUMNS: [&str; 7] = [
    "event",
    "step",
    "t_s",
    "gap_m",
    "follower_speed_mps",
    "relative_speed_mps",
    "leader_speed_mps",
];

/// Tolerances of the events reader.
///
/// ```
/// let c = headway_io::events::EventsConfig::default();
/// assert_eq!(c.negative_speed_tolerance_mps, 0.0);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventsConfig {
    /// How far below zero a speed may be (measurement noise), m/s. The real
    /// test file has no negative speed (follower 5.0 to 25.5 m/s), so 0 \[choice].
    pub negative_speed_tolerance_mps: f64,
    /// Largest plausible speed, m/s (162 km/h); a file in ft/s read as m/s
    /// usually exceeds it \[choice].
    pub max_speed_mps: f64,
    /// Largest allowed `|relative - (leader - follower)|`, m/s. The real file
    /// holds it to 1e-6 (six-decimal rounding) \[choice].
    pub relative_speed_tolerance_mps: f64,
    /// Largest allowed deviation of `t_s` from `t_first + (step - step_first) dt`, s \[choice].
    pub time_tolerance_s: f64,
    /// Resolution the inferred time step is rounded to, s (1 ns) \[choice].
    pub dt_resolution_s: f64,
}

impl Default for EventsConfig {
    fn default() -> Self {
        Self {
            negative_speed_tolerance_mps: 0.0,
            max_speed_mps: 45.0,
            relative_speed_tolerance_mps: 1e-3,
            time_tolerance_s: 1e-6,
            dt_resolution_s: 1e-9,
        }
    }
}

/// Read an events CSV with the default tolerances ([`EventsConfig::default`]).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("e.csv");
/// std::fs::write(&p, "event,step,t_s,gap_m,follower_speed_mps,relative_speed_mps,leader_speed_mps\n\
///     a,0,0.0,10,5,1,6\na,1,0.1,10.1,5,1,6\n").unwrap();
/// let ev = headway_io::events::read_events(&p).unwrap();
/// assert_eq!(ev.len(), 1);
/// assert_eq!(ev[0].gap_m, vec![10.0, 10.1]);
/// assert!((ev[0].dt - 0.1).abs() < 1e-12);
/// ```
pub fn read_events(path: &Path) -> Result<Vec<Event>> {
    read_events_with(path, &EventsConfig::default())
}

/// Read an events CSV with explicit tolerances; a gzip-compressed file
/// (such as the shipped `data/`) is read the same way.
pub fn read_events_with(path: &Path, cfg: &EventsConfig) -> Result<Vec<Event>> {
    let bytes = crate::gzip::read_maybe_gzip(path).context("reading an events file")?;
    parse_events(&bytes[..], &path.display().to_string(), cfg)
}

/// One row before grouping (line kept for messages).
struct Row {
    line: u64,
    step: u64,
    t: f64,
}

/// Parse events from any reader; `name` is used in messages.
///
/// ```
/// let csv = "event,step,t_s,gap_m,follower_speed_mps,relative_speed_mps,leader_speed_mps\n\
///     1,0,0.0,10,5,1,6\n1,1,0.1,10.1,-5,1,6\n";
/// let cfg = headway_io::events::EventsConfig::default();
/// let err = headway_io::events::parse_events(csv.as_bytes(), "mem.csv", &cfg).unwrap_err();
/// assert!(format!("{err:#}").contains("mem.csv:3"));
/// // A negative gap anywhere in an event, as a NaN is.
/// let csv = "event,step,t_s,gap_m,follower_speed_mps,relative_speed_mps,leader_speed_mps\n\
///     1,0,0.0,10,5,1,6\n1,1,0.1,-0.5,5,1,6\n1,2,0.2,10,5,1,6\n";
/// let err = format!("{:#}", headway_io::events::parse_events(csv.as_bytes(), "mem.csv", &cfg).unwrap_err());
/// assert!(err.contains("mem.csv:3") && err.contains("gap_m") && err.contains("negative gap"), "{err}");
/// ```
pub fn parse_events(bytes: &[u8], name: &str, cfg: &EventsConfig) -> Result<Vec<Event>> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_reader(bytes);
    let mut lines = crate::cells::Lines::new(bytes);
    let header = rdr
        .byte_headers()
        .with_context(|| format!("{name}:1: cannot read the header"))?
        .clone();
    let found: Vec<String> = header
        .iter()
        .map(|h| String::from_utf8_lossy(h).trim().to_string())
        .collect();
    if found.is_empty() || (found.len() == 1 && found[0].is_empty()) {
        bail!(
            "{name}: the file is empty (expected the header {})",
            COLUMNS.join(",")
        );
    }
    if found != COLUMNS {
        bail!(
            "{name}:1: header must be `{}`, found `{}`",
            COLUMNS.join(","),
            found.join(",")
        );
    }

    let mut events: Vec<Event> = Vec::new();
    let mut rows: Vec<Vec<Row>> = Vec::new();
    let mut seen: HashSet<String> = HashSet::new();
    let mut rec = csv::ByteRecord::new();
    loop {
        let more = rdr
            .read_byte_record(&mut rec)
            .with_context(|| format!("{name}: CSV syntax error"))?;
        if !more {
            break;
        }
        let line = lines.at(rec.position().map_or(0, |p| p.byte()));
        if rec.len() == 1
            && rec
                .get(0)
                .is_some_and(|c| c.iter().all(u8::is_ascii_whitespace))
        {
            bail!("{name}:{line}: empty line inside the data");
        }
        if rec.len() != COLUMNS.len() {
            let missing: Vec<&str> = COLUMNS.iter().skip(rec.len()).copied().collect();
            if rec.len() < COLUMNS.len() {
                bail!(
                    "{name}:{line}: truncated row: {} of {} fields (missing {})",
                    rec.len(),
                    COLUMNS.len(),
                    missing.join(", ")
                );
            }
            bail!(
                "{name}:{line}: row has {} fields, expected {}",
                rec.len(),
                COLUMNS.len()
            );
        }
        let id = std::str::from_utf8(&rec[0])
            .map(str::trim)
            .with_context(|| format!("{name}:{line}: column `event` is not UTF-8"))?;
        if id.is_empty() {
            bail!("{name}:{line}: column `event` is empty");
        }
        let step_s = cell_str(&rec, 1, name, line)?;
        let step: u64 = step_s.parse().map_err(|_| {
            anyhow::anyhow!(
                "{name}:{line}: column `step`: `{step_s}` is not a non-negative integer"
            )
        })?;
        let t = num(&rec, 2, name, line)?;
        let gap = num(&rec, 3, name, line)?;
        let vf = num(&rec, 4, name, line)?;
        let dv = num(&rec, 5, name, line)?;
        let vl = num(&rec, 6, name, line)?;
        for (col, v) in [(4, vf), (6, vl)] {
            if v < -cfg.negative_speed_tolerance_mps {
                bail!(
                    "{name}:{line}: column `{}`: negative speed {v} m/s (tolerance {} m/s)",
                    COLUMNS[col],
                    cfg.negative_speed_tolerance_mps
                );
            }
            if v > cfg.max_speed_mps {
                bail!(
                    "{name}:{line}: column `{}`: speed {v} m/s exceeds the plausible {} m/s (a file in ft/s read as m/s?)",
                    COLUMNS[col],
                    cfg.max_speed_mps
                );
            }
        }
        if gap < 0.0 {
            bail!(
                "{name}:{line}: column `gap_m`: negative gap {gap} m (a bumper-to-bumper gap is at least 0 m; the vehicles overlap)"
            );
        }
        if (dv - (vl - vf)).abs() > cfg.relative_speed_tolerance_mps {
            bail!(
                "{name}:{line}: column `relative_speed_mps`: {dv} differs from leader - follower = {} by more than {} m/s",
                vl - vf,
                cfg.relative_speed_tolerance_mps
            );
        }

        let same = events.last().is_some_and(|e| e.id == id);
        if !same {
            if !seen.insert(id.to_string()) {
                bail!("{name}:{line}: event `{id}` appears again after other events (rows of one event must be contiguous)");
            }
            events.push(Event {
                id: id.to_string(),
                dt: 0.0,
                gap_m: Vec::new(),
                follower_speed_mps: Vec::new(),
                relative_speed_mps: Vec::new(),
                leader_speed_mps: Vec::new(),
            });
            rows.push(Vec::new());
        }
        let (e, r) = match (events.last_mut(), rows.last_mut()) {
            (Some(e), Some(r)) => (e, r),
            _ => bail!("{name}:{line}: internal error: no current event"),
        };
        if let Some(prev) = r.last() {
            if step != prev.step + 1 {
                bail!(
                    "{name}:{line}: event `{id}`: step {step} follows step {} (steps must be consecutive)",
                    prev.step
                );
            }
        }
        r.push(Row { line, step, t });
        e.gap_m.push(gap);
        e.follower_speed_mps.push(vf);
        e.relative_speed_mps.push(dv);
        e.leader_speed_mps.push(vl);
    }
    if events.is_empty() {
        bail!("{name}: no data rows after the header");
    }

    // Infer the time step from the first event, then check every row.
    let dt = {
        let (first, r) = (&events[0], &rows[0]);
        if r.len() < 2 {
            bail!(
                "{name}:{}: event `{}` has a single row; at least 2 steps are needed to infer the time step",
                r[0].line,
                first.id
            );
        }
        let raw = r[1].t - r[0].t;
        let dt = (raw / cfg.dt_resolution_s).round() * cfg.dt_resolution_s;
        if dt.is_nan() || dt <= 0.0 {
            bail!(
                "{name}:{}: event `{}`: t_s does not increase (inferred time step {raw} s)",
                r[1].line,
                first.id
            );
        }
        dt
    };
    let first_id = events[0].id.clone();
    for (e, r) in events.iter_mut().zip(&rows) {
        if r.len() < 2 {
            bail!(
                "{name}:{}: event `{}` has a single row; an event needs at least 2 steps",
                r[0].line,
                e.id
            );
        }
        let (s0, t0) = (r[0].step, r[0].t);
        for row in r {
            let want = t0 + (row.step - s0) as f64 * dt;
            if (row.t - want).abs() > cfg.time_tolerance_s {
                bail!(
                    "{name}:{}: event `{}`: t_s = {} but the time step {dt} s (inferred from event `{}`) gives {want}",
                    row.line,
                    e.id,
                    row.t,
                    first_id
                );
            }
        }
        e.dt = dt;
    }
    Ok(events)
}

/// Cell `i` as trimmed UTF-8.
fn cell_str<'a>(rec: &'a csv::ByteRecord, i: usize, name: &str, line: u64) -> Result<&'a str> {
    crate::cells::utf8(rec, i, name, line, COLUMNS[i])
}

/// Cell `i` as a finite number.
fn num(rec: &csv::ByteRecord, i: usize, name: &str, line: u64) -> Result<f64> {
    crate::cells::number(rec, i, name, line, COLUMNS[i])
}

/// Write events in the same format, atomically (temporary file, then rename);
/// gzip-compressed when the name ends in `.gz`.
///
/// All events must share one time step and have equally long series; the
/// numbers are written in their shortest exact form, so reading the file
/// back gives the same values.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let p = dir.path().join("out.csv");
/// let e = headway_io::events::Event {
///     id: "x".into(), dt: 0.1,
///     gap_m: vec![10.0, 10.1], follower_speed_mps: vec![5.0, 5.0],
///     relative_speed_mps: vec![1.0, 1.0], leader_speed_mps: vec![6.0, 6.0],
/// };
/// headway_io::events::write_events(&p, &[e.clone()]).unwrap();
/// assert_eq!(headway_io::events::read_events(&p).unwrap(), vec![e.clone()]);
/// let gz = dir.path().join("out.csv.gz");
/// headway_io::events::write_events(&gz, &[e.clone()]).unwrap();
/// assert!(headway_io::gzip::is_gzip(&std::fs::read(&gz).unwrap()));
/// assert_eq!(headway_io::events::read_events(&gz).unwrap(), vec![e]);
/// ```
pub fn write_events(path: &Path, events: &[Event]) -> Result<()> {
    let mut bytes = events_to_csv(events)
        .with_context(|| format!("cannot write events to {}", path.display()))?;
    if crate::gzip::wants_gzip(path) {
        bytes = crate::gzip::compress(&bytes)
            .with_context(|| format!("cannot write events to {}", path.display()))?;
    }
    crate::output::write_atomic(path, &bytes)?;
    Ok(())
}

/// Serialise events into CSV bytes (see [`write_events`]).
pub fn events_to_csv(events: &[Event]) -> Result<Vec<u8>> {
    let cfg = EventsConfig::default();
    let dt = events.first().map(|e| e.dt).unwrap_or(0.1);
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(COLUMNS)?;
    let mut ids = HashSet::new();
    for e in events {
        if e.id.trim().is_empty() || e.id.trim() != e.id {
            bail!(
                "event id `{}` must be non-empty without surrounding spaces",
                e.id
            );
        }
        if !ids.insert(e.id.as_str()) {
            bail!("event id `{}` is used twice", e.id);
        }
        if (e.dt - dt).abs() > cfg.dt_resolution_s || e.dt.is_nan() || e.dt <= 0.0 {
            bail!("event `{}`: time step {} s differs from the file's {dt} s (one constant step per file)", e.id, e.dt);
        }
        let n = e.len();
        if n < 2
            || e.follower_speed_mps.len() != n
            || e.relative_speed_mps.len() != n
            || e.leader_speed_mps.len() != n
        {
            bail!(
                "event `{}`: series must be equally long with at least 2 steps",
                e.id
            );
        }
        for i in 0..n {
            let t = ((i as f64 * dt) / cfg.dt_resolution_s).round() * cfg.dt_resolution_s;
            w.write_record([
                e.id.clone(),
                i.to_string(),
                t.to_string(),
                e.gap_m[i].to_string(),
                e.follower_speed_mps[i].to_string(),
                e.relative_speed_mps[i].to_string(),
                e.leader_speed_mps[i].to_string(),
            ])?;
        }
    }
    w.into_inner()
        .map_err(|e| anyhow::anyhow!("cannot finish the CSV: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str =
        "event,step,t_s,gap_m,follower_speed_mps,relative_speed_mps,leader_speed_mps\n";

    fn parse(body: &str) -> Result<Vec<Event>> {
        parse_events(
            format!("{HEAD}{body}").as_bytes(),
            "t.csv",
            &EventsConfig::default(),
        )
    }

    fn err(body: &str) -> String {
        format!("{:#}", parse(body).unwrap_err())
    }

    #[test]
    fn hand_checked_values() {
        let ev = parse("7,0,0.0,19.5,8.5,-2.5,6.0\n7,1,0.1,19.25,8.5,-2.5,6.0\n7,2,0.2,19.0,8.5,-2.5,6.0\n8,0,0.0,5,1,0,1\n8,1,0.1,5,1,0,1\n")
            .unwrap();
        assert_eq!(ev.len(), 2);
        assert_eq!(ev[0].id, "7");
        assert_eq!(ev[0].gap_m, vec![19.5, 19.25, 19.0]);
        assert_eq!(ev[0].follower_speed_mps, vec![8.5; 3]);
        assert_eq!(ev[0].relative_speed_mps, vec![-2.5; 3]);
        assert_eq!(ev[0].leader_speed_mps, vec![6.0; 3]);
        assert_eq!(ev[0].dt, 0.1);
        assert_eq!(ev[1].len(), 2);
        assert!((ev[0].duration_s() - 0.2).abs() < 1e-12);
    }

    #[test]
    fn roundtrip_is_exact() {
        let mk = |id: &str, n: usize, k: f64| Event {
            id: id.into(),
            dt: 0.1,
            gap_m: (0..n).map(|i| 10.0 + k * (i as f64).sin()).collect(),
            follower_speed_mps: (0..n).map(|i| 5.0 + 0.1 * i as f64 / 3.0).collect(),
            relative_speed_mps: (0..n).map(|i| (i as f64 * 0.7).cos() / 7.0).collect(),
            leader_speed_mps: vec![0.0; n],
        };
        let mut evs = vec![mk("a", 50, 1.0), mk("b b", 3, 2.0), mk("1,2", 400, 0.5)];
        for e in &mut evs {
            for i in 0..e.len() {
                e.leader_speed_mps[i] = e.follower_speed_mps[i] + e.relative_speed_mps[i];
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.csv");
        write_events(&p, &evs).unwrap();
        let back = read_events(&p).unwrap();
        assert_eq!(back, evs);
        // No staging file left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn writer_refuses_inconsistent_events() {
        let e = Event {
            id: "a".into(),
            dt: 0.1,
            gap_m: vec![1.0, 2.0],
            follower_speed_mps: vec![1.0],
            relative_speed_mps: vec![0.0, 0.0],
            leader_speed_mps: vec![1.0, 1.0],
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.csv");
        let m = format!(
            "{:#}",
            write_events(&p, std::slice::from_ref(&e)).unwrap_err()
        );
        assert!(m.contains("equally long") && m.contains("x.csv"), "{m}");
        assert!(!p.exists());
        let mut e2 = e.clone();
        e2.follower_speed_mps = vec![1.0, 1.0];
        let mut e3 = e2.clone();
        e3.id = "b".into();
        e3.dt = 0.2;
        let m = format!("{:#}", write_events(&p, &[e2.clone(), e3]).unwrap_err());
        assert!(m.contains("time step"), "{m}");
        let m = format!("{:#}", write_events(&p, &[e2.clone(), e2]).unwrap_err());
        assert!(m.contains("used twice"), "{m}");
    }

    #[test]
    fn truncated_row_names_file_and_line() {
        let m = err("1,0,0.0,10,5,1,6\n1,1,0.1,10.1,5\n");
        assert!(
            m.contains("t.csv:3") && m.contains("truncated") && m.contains("relative_speed_mps"),
            "{m}"
        );
    }

    #[test]
    fn too_many_fields() {
        let m = err("1,0,0.0,10,5,1,6,9\n");
        assert!(m.contains("t.csv:2") && m.contains("8 fields"), "{m}");
    }

    #[test]
    fn non_numeric_cell() {
        let m = err("1,0,0.0,10,5,1,6\n1,1,0.1,abc,5,1,6\n");
        assert!(
            m.contains("t.csv:3") && m.contains("gap_m") && m.contains("abc"),
            "{m}"
        );
        let m = err("1,0,0.0,10,5,1,6\n1,x,0.1,10,5,1,6\n");
        assert!(m.contains("t.csv:3") && m.contains("step"), "{m}");
        let m = err("1,0,0.0,NaN,5,1,6\n");
        assert!(m.contains("t.csv:2") && m.contains("not finite"), "{m}");
        let m = err("1,0,0.0,,5,1,6\n");
        assert!(m.contains("t.csv:2") && m.contains("empty"), "{m}");
        let m = err(",0,0.0,1,5,1,6\n");
        assert!(
            m.contains("t.csv:2") && m.contains("`event` is empty"),
            "{m}"
        );
    }

    #[test]
    fn negative_speed() {
        let m = err("1,0,0.0,10,5,1,6\n1,1,0.1,10,-0.5,6.5,6\n");
        assert!(
            m.contains("t.csv:3") && m.contains("follower_speed_mps") && m.contains("negative"),
            "{m}"
        );
        // A tolerance lets small noise through.
        let cfg = EventsConfig {
            negative_speed_tolerance_mps: 0.01,
            ..EventsConfig::default()
        };
        let body = format!("{HEAD}1,0,0.0,10,5,1,6\n1,1,0.1,10,-0.005,6.005,6\n");
        assert!(parse_events(body.as_bytes(), "t.csv", &cfg).is_ok());
    }

    #[test]
    fn feet_speeds_read_as_metres() {
        // 60 ft/s = 18 m/s; 60 "m/s" is implausible.
        let m = err("1,0,0.0,30,60,5,65\n1,1,0.1,30.5,60,5,65\n");
        assert!(m.contains("t.csv:2") && m.contains("ft/s"), "{m}");
    }

    #[test]
    fn relative_speed_must_match() {
        let m = err("1,0,0.0,10,5,1,6\n1,1,0.1,10,5,1.5,6\n");
        assert!(
            m.contains("t.csv:3") && m.contains("relative_speed_mps"),
            "{m}"
        );
    }

    #[test]
    fn steps_and_times() {
        let m = err("1,0,0.0,10,5,1,6\n1,2,0.2,10,5,1,6\n");
        assert!(m.contains("t.csv:3") && m.contains("consecutive"), "{m}");
        let m = err("1,0,0.0,10,5,1,6\n1,1,0.1,10,5,1,6\n2,0,0.0,10,5,1,6\n2,1,0.2,10,5,1,6\n");
        assert!(m.contains("t.csv:5") && m.contains("t_s"), "{m}");
        let m = err("1,0,0.0,10,5,1,6\n1,1,0.1,10,5,1,6\n1,2,0.25,10,5,1,6\n");
        assert!(m.contains("t.csv:4"), "{m}");
        let m = err("1,0,0.0,10,5,1,6\n1,1,0.1,10,5,1,6\n2,0,0.0,10,5,1,6\n2,1,0.1,10,5,1,6\n1,2,0.2,10,5,1,6\n");
        assert!(m.contains("t.csv:6") && m.contains("contiguous"), "{m}");
        let m = err("1,0,0.0,10,5,1,6\n1,1,0.1,10,5,1,6\n2,0,0.0,10,5,1,6\n");
        assert!(m.contains("t.csv:4") && m.contains("single row"), "{m}");
        let m = err("1,0,0.0,10,5,1,6\n1,1,0.0,10,5,1,6\n");
        assert!(m.contains("does not increase"), "{m}");
        // Steps may start anywhere and times at any origin.
        let ev = parse("1,5,3.0,10,5,1,6\n1,6,3.1,10,5,1,6\n").unwrap();
        assert_eq!(ev[0].dt, 0.1);
    }

    #[test]
    fn header_and_empty() {
        let m = format!(
            "{:#}",
            parse_events("".as_bytes(), "t.csv", &EventsConfig::default()).unwrap_err()
        );
        assert!(m.contains("t.csv") && m.contains("empty"), "{m}");
        let m = format!(
            "{:#}",
            parse_events(HEAD.as_bytes(), "t.csv", &EventsConfig::default()).unwrap_err()
        );
        assert!(m.contains("no data rows"), "{m}");
        let m = format!(
            "{:#}",
            parse_events(
                "event,step,t,gap\n1,0,0,1\n".as_bytes(),
                "t.csv",
                &EventsConfig::default()
            )
            .unwrap_err()
        );
        assert!(m.contains("t.csv:1") && m.contains("header"), "{m}");
        // Blank lines are skipped, and the line numbers still count them.
        assert_eq!(
            parse("1,0,0.0,10,5,1,6\n\n1,1,0.1,10,5,1,6\n").unwrap()[0].len(),
            2
        );
        let m = err("1,0,0.0,10,5,1,6\n\n1,1,0.1,x,5,1,6\n");
        assert!(m.contains("t.csv:4"), "{m}");
    }

    #[test]
    fn missing_file_names_it() {
        let m = format!(
            "{:#}",
            read_events(Path::new("/nonexistent/ev.csv")).unwrap_err()
        );
        assert!(m.contains("/nonexistent/ev.csv"), "{m}");
    }
}
