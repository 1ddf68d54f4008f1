//! The official raw NGSIM trajectory files (US DOT FHWA layout, feet, 10 Hz)
//! and the extraction of car-following events from them (spec §4).
//!
//! Two variants are read:
//! - whitespace-separated text without a header (the original
//!   `trajectories-0400-0415.txt` files), 18 columns in the US DOT order
//!   [`COLUMNS`];
//! - comma-separated with a header row (the data.transportation.gov export,
//!   which adds columns such as `O_Zone` or `Location`); columns are then
//!   found by name, ignoring case (`v_length` or `v_Length`).
//!
//! An event is a run of frames in which the same follower follows the same
//! leader (`Preceding`) in the same lane, both vehicles present in every
//! frame with no frame gap, lasting at least [`RawNgsimConfig::min_duration_s`].
//! Gap = leader `Local_Y` - follower `Local_Y` - leader `v_Length`, in metres.

use std::collections::HashMap;
use std::io::BufRead;
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::Event;

/// The 18 US DOT columns in file order.
pub const COLUMNS: [&str; 18] = [
    "Vehicle_ID",
    "Frame_ID",
    "Total_Frames",
    "Global_Time",
    "Local_X",
    "Local_Y",
    "Global_X",
    "Global_Y",
    "v_Length",
    "v_Width",
    "v_Class",
    "v_Vel",
    "v_Acc",
    "Lane_ID",
    "Preceding",
    "Following",
    "Space_Headway",
    "Time_Headway",
];

/// The columns the extractor needs (indices into [`COLUMNS`]).
const NEEDED: [usize; 7] = [0, 1, 5, 8, 11, 13, 14];

/// Settings of the raw reader and event extractor.
///
/// ```
/// let c = host::leaders::raw_ngsim::RawNgsimConfig::default();
/// assert_eq!(c.min_duration_s, 15.0);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawNgsimConfig {
    /// Frame period, s (NGSIM: 10 Hz).
    pub dt_s: f64,
    /// Shortest event kept, s, measured first to last frame (spec §4 / issue: 15 s).
    pub min_duration_s: f64,
    /// Metres per file length unit (NGSIM: feet).
    pub length_unit_m: f64,
    /// How far below zero a speed may be, m/s [choice].
    pub negative_speed_tolerance_mps: f64,
}

impl Default for RawNgsimConfig {
    fn default() -> Self {
        Self { dt_s: 0.1, min_duration_s: 15.0, length_unit_m: 0.3048, negative_speed_tolerance_mps: 0.0 }
    }
}

/// One raw row, only the fields the extractor uses, in the file's units (feet).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawRow {
    /// 1-based line in the file.
    pub line: u64,
    /// `Vehicle_ID`.
    pub vehicle: u32,
    /// `Frame_ID` (0.1 s frames).
    pub frame: u32,
    /// `Local_Y`: front bumper position along the road, ft.
    pub local_y: f64,
    /// `v_Length`, ft.
    pub length: f64,
    /// `v_Vel`, ft/s.
    pub speed: f64,
    /// `Lane_ID`.
    pub lane: i32,
    /// `Preceding`: the leader's `Vehicle_ID`, 0 for none.
    pub preceding: u32,
}

/// Read a raw NGSIM file (either variant, detected from its first line).
pub fn read_raw(path: &Path, cfg: &RawNgsimConfig) -> Result<Vec<RawRow>> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path).with_context(|| format!("cannot open raw NGSIM file {name}"))?;
    let mut reader = std::io::BufReader::new(file);
    let mut first = String::new();
    reader.read_line(&mut first).with_context(|| format!("{name}:1: cannot read"))?;
    if first.trim().is_empty() {
        bail!("{name}: the file is empty or starts with an empty line");
    }
    let comma = first.contains(',');
    let first_fields: Vec<String> = split(&first, comma).map(str::to_string).collect();
    let has_header = first_fields.first().is_some_and(|f| f.parse::<f64>().is_err());
    let index: [usize; 7] = if has_header {
        let mut idx = [0usize; 7];
        for (k, &c) in NEEDED.iter().enumerate() {
            idx[k] = first_fields
                .iter()
                .position(|h| h.trim().eq_ignore_ascii_case(COLUMNS[c]))
                .with_context(|| format!("{name}:1: the header has no column `{}`", COLUMNS[c]))?;
        }
        idx
    } else {
        NEEDED
    };
    let width = if has_header { first_fields.len() } else { COLUMNS.len() };

    let mut rows = Vec::new();
    let mut handle = |fields: &[&str], line: u64| -> Result<()> {
        if fields.len() < width {
            bail!("{name}:{line}: truncated row: {} of {width} fields", fields.len());
        }
        if fields.len() > width {
            bail!("{name}:{line}: row has {} fields, expected {width}", fields.len());
        }
        let get = |k: usize| -> Result<f64> {
            let s = fields[index[k]].trim();
            let v: f64 = s.parse().map_err(|_| {
                anyhow::anyhow!("{name}:{line}: column `{}`: `{s}` is not a number", COLUMNS[NEEDED[k]])
            })?;
            if !v.is_finite() {
                bail!("{name}:{line}: column `{}`: `{s}` is not finite", COLUMNS[NEEDED[k]]);
            }
            Ok(v)
        };
        let int = |k: usize| -> Result<f64> {
            let v = get(k)?;
            if v.fract() != 0.0 || v < 0.0 || v > u32::MAX as f64 {
                bail!("{name}:{line}: column `{}`: {v} is not a non-negative integer", COLUMNS[NEEDED[k]]);
            }
            Ok(v)
        };
        let speed = get(4)?;
        if speed * cfg.length_unit_m < -cfg.negative_speed_tolerance_mps {
            bail!("{name}:{line}: column `v_Vel`: negative speed {speed}");
        }
        let length = get(3)?;
        if length <= 0.0 {
            bail!("{name}:{line}: column `v_Length`: {length} is not a positive length");
        }
        let lane = get(5)?;
        if lane.fract() != 0.0 {
            bail!("{name}:{line}: column `Lane_ID`: {lane} is not an integer");
        }
        rows.push(RawRow {
            line,
            vehicle: int(0)? as u32,
            frame: int(1)? as u32,
            local_y: get(2)?,
            length,
            speed,
            lane: lane as i32,
            preceding: int(6)? as u32,
        });
        Ok(())
    };

    let mut line_no: u64 = 1;
    if !has_header {
        let fields: Vec<&str> = split(&first, comma).collect();
        handle(&fields, 1)?;
    }
    // Raw NGSIM files quote nothing, so a plain split is exact and keeps
    // line numbers as an editor shows them.
    for l in reader.lines() {
        line_no += 1;
        let l = l.with_context(|| format!("{name}:{line_no}: cannot read"))?;
        if l.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = split(&l, comma).collect();
        handle(&fields, line_no)?;
    }
    if rows.is_empty() {
        bail!("{name}: no data rows");
    }
    Ok(rows)
}

/// Split a line on commas or on runs of whitespace.
fn split(line: &str, comma: bool) -> Box<dyn Iterator<Item = &str> + '_> {
    if comma {
        Box::new(line.trim_end_matches(['\r', '\n']).split(',').map(str::trim))
    } else {
        Box::new(line.split_whitespace())
    }
}

/// Extract car-following events from raw rows (see the module doc).
///
/// `name` is used in messages. Events come sorted by follower, then start
/// frame, with ids `raw_f<follower>_l<leader>_fr<first frame>`.
///
/// ```
/// use host::leaders::raw_ngsim::{extract_events, RawNgsimConfig, RawRow};
/// let mut rows = Vec::new();
/// for f in 0..200u32 {
///     let t = f as f64 * 0.1;
///     rows.push(RawRow { line: 0, vehicle: 1, frame: f, local_y: 100.0 + 30.0 * t, length: 15.0, speed: 30.0, lane: 2, preceding: 0 });
///     rows.push(RawRow { line: 0, vehicle: 2, frame: f, local_y: 50.0 + 30.0 * t, length: 15.0, speed: 30.0, lane: 2, preceding: 1 });
/// }
/// let ev = extract_events(&rows, &RawNgsimConfig::default(), "mem").unwrap();
/// assert_eq!(ev.len(), 1);
/// assert!((ev[0].gap_m[0] - 35.0 * 0.3048).abs() < 1e-9);
/// ```
pub fn extract_events(rows: &[RawRow], cfg: &RawNgsimConfig, name: &str) -> Result<Vec<Event>> {
    let mut at: HashMap<(u32, u32), usize> = HashMap::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        if let Some(j) = at.insert((r.vehicle, r.frame), i) {
            bail!(
                "{name}:{}: vehicle {} appears twice in frame {} (first at line {})",
                r.line,
                r.vehicle,
                r.frame,
                rows[j].line
            );
        }
    }
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by_key(|&i| (rows[i].vehicle, rows[i].frame));

    let k = cfg.length_unit_m;
    let min_steps = (cfg.min_duration_s / cfg.dt_s - 1e-9).ceil() as usize + 1;
    let mut events = Vec::new();
    // Current run: (leader, lane, follower row indices, leader row indices).
    let mut run: Option<(u32, i32, Vec<usize>, Vec<usize>)> = None;
    let flush = |run: &mut Option<(u32, i32, Vec<usize>, Vec<usize>)>, events: &mut Vec<Event>| {
        if let Some((leader, _, fi, li)) = run.take() {
            if fi.len() >= min_steps {
                let f0 = &rows[fi[0]];
                let mut e = Event {
                    id: format!("raw_f{}_l{}_fr{}", f0.vehicle, leader, f0.frame),
                    dt: cfg.dt_s,
                    gap_m: Vec::with_capacity(fi.len()),
                    follower_speed_mps: Vec::with_capacity(fi.len()),
                    relative_speed_mps: Vec::with_capacity(fi.len()),
                    leader_speed_mps: Vec::with_capacity(fi.len()),
                };
                for (&a, &b) in fi.iter().zip(&li) {
                    let (f, l) = (&rows[a], &rows[b]);
                    e.gap_m.push((l.local_y - f.local_y - l.length) * k);
                    e.follower_speed_mps.push(f.speed * k);
                    e.leader_speed_mps.push(l.speed * k);
                    e.relative_speed_mps.push((l.speed - f.speed) * k);
                }
                events.push(e);
            }
        }
    };
    let mut prev: Option<&RawRow> = None;
    for &i in &order {
        let r = &rows[i];
        let leader_row = if r.preceding != 0 { at.get(&(r.preceding, r.frame)).copied() } else { None };
        let qualifies = leader_row.filter(|&j| rows[j].lane == r.lane);
        let continues = match (&run, prev, qualifies) {
            (Some((leader, lane, _, _)), Some(p), Some(_)) => {
                p.vehicle == r.vehicle && r.frame == p.frame + 1 && *leader == r.preceding && *lane == r.lane
            }
            _ => false,
        };
        if !continues {
            flush(&mut run, &mut events);
            if let Some(j) = qualifies {
                run = Some((r.preceding, r.lane, vec![i], vec![j]));
            }
        } else if let (Some((_, _, fi, li)), Some(j)) = (run.as_mut(), qualifies) {
            fi.push(i);
            li.push(j);
        }
        prev = Some(r);
    }
    flush(&mut run, &mut events);
    Ok(events)
}

/// Read a raw NGSIM file and extract its events.
pub fn events_from_file(path: &Path, cfg: &RawNgsimConfig) -> Result<Vec<Event>> {
    let rows = read_raw(path, cfg)?;
    extract_events(&rows, cfg, &path.display().to_string())
}
