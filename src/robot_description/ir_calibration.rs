//! Fitting a description's response curves from a calibration table (the paper's
//! Table I procedure: each sensor facing a perpendicular wood wall at known distances,
//! several readings at each), for `gridfuse calibrate-ir`.
//!
//! The table is CSV with a header naming the columns `distance_mm`, `sensor` (0..7, in
//! the description's order) and `reading` (counts), in any order; other columns are
//! ignored, `#` starts a comment line. Every sensor needs readings at the same
//! distances, at least two of them.
//!
//! The fit: each sensor's response at each distance is the mean of its readings, made
//! non-increasing with distance (a reading that rises again, from noise, is held at the
//! one before); the noise becomes a `table` model of σ against the mean reading, pooled
//! over the sensors at each distance. Body, drive, mounts, cone and baseline stay as
//! the base description has them.

use std::collections::BTreeMap;
use std::path::Path;

use crate::constants::N_SENSORS;
use crate::robot_description::noise::{NoiseSpec, NoiseTable};
use crate::robot_description::RobotDescription;
use crate::{Error, Result};

/// One calibration reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationReading {
    /// Distance from the sensor to the wall, mm.
    pub distance_mm: f64,
    /// Sensor index, 0..8.
    pub sensor: usize,
    /// The reading, counts.
    pub reading: f64,
}

/// Most rows a calibration table may have.
pub const MAX_CALIBRATION_ROWS: usize = 1_000_000;

/// Parses a calibration table; errors name the file, line and column.
pub fn parse_table(text: &str, path: &Path, reading_max: u16) -> Result<Vec<CalibrationReading>> {
    let mut cols: Option<[usize; 3]> = None;
    let mut rows = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let n = i + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let Some(c) = cols else {
            let find = |name: &str| {
                cells.iter().position(|c| *c == name).ok_or_else(|| {
                    Error::parse(
                        path,
                        n,
                        name,
                        format!("the header needs the columns distance_mm, sensor and reading; {name} is missing"),
                    )
                })
            };
            cols = Some([find("distance_mm")?, find("sensor")?, find("reading")?]);
            continue;
        };
        let cell = |k: usize, name: &str| -> Result<&str> {
            cells.get(c[k]).copied().ok_or_else(|| {
                Error::parse(
                    path,
                    n,
                    name,
                    format!("the row has {} columns, no {name}", cells.len()),
                )
            })
        };
        let num = |k: usize, name: &str| -> Result<f64> {
            let t = cell(k, name)?;
            t.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| Error::parse(path, n, name, format!("expected a number, got {t:?}")))
        };
        let distance_mm = num(0, "distance_mm")?;
        if !(0.0..=2000.0).contains(&distance_mm) {
            return Err(Error::parse(
                path,
                n,
                "distance_mm",
                format!("{distance_mm} is outside 0..=2000 mm"),
            ));
        }
        let t = cell(1, "sensor")?;
        let sensor = t
            .parse::<usize>()
            .ok()
            .filter(|s| *s < N_SENSORS)
            .ok_or_else(|| {
                Error::parse(
                    path,
                    n,
                    "sensor",
                    format!("expected a sensor index 0..{}, got {t:?}", N_SENSORS - 1),
                )
            })?;
        let reading = num(2, "reading")?;
        if !(0.0..=f64::from(reading_max)).contains(&reading) {
            return Err(Error::parse(
                path,
                n,
                "reading",
                format!("{reading} is outside the robot's 0..{reading_max}"),
            ));
        }
        if rows.len() >= MAX_CALIBRATION_ROWS {
            return Err(Error::parse(
                path,
                n,
                "(row)",
                format!("more than {MAX_CALIBRATION_ROWS} rows (a fixed limit of gridfuse)"),
            ));
        }
        rows.push(CalibrationReading {
            distance_mm,
            sensor,
            reading,
        });
    }
    if cols.is_none() {
        return Err(Error::parse(
            path,
            1,
            "(header)",
            "empty table: no header line",
        ));
    }
    Ok(rows)
}

/// Fits `base`'s response curves and noise to the readings (see the module docs).
pub fn fit(
    base: &RobotDescription,
    rows: &[CalibrationReading],
    path: &Path,
) -> Result<RobotDescription> {
    // distance (as bits, ordered) → per sensor (sum, sum², n).
    let mut by_d: BTreeMap<u64, [(f64, f64, usize); N_SENSORS]> = BTreeMap::new();
    for r in rows {
        let e = by_d
            .entry(r.distance_mm.to_bits())
            .or_insert([(0.0, 0.0, 0); N_SENSORS]);
        let s = &mut e[r.sensor];
        s.0 += r.reading;
        s.1 += r.reading * r.reading;
        s.2 += 1;
    }
    let mut ds: Vec<f64> = by_d.keys().map(|b| f64::from_bits(*b)).collect();
    ds.sort_by(f64::total_cmp);
    if ds.len() < 2 {
        return Err(Error::invalid(
            path,
            format!("needs readings at 2 distances or more, got {}", ds.len()),
        ));
    }
    let mut means = vec![vec![0.0; ds.len()]; N_SENSORS];
    let mut sigma = vec![(0.0, 0.0); ds.len()];
    for (k, d) in ds.iter().enumerate() {
        let e = &by_d[&d.to_bits()];
        for (i, s) in e.iter().enumerate() {
            if s.2 == 0 {
                return Err(Error::invalid(path, format!("sensor {i} has no reading at {d} mm (every sensor needs the same distances)")));
            }
            let n = s.2 as f64;
            let m = s.0 / n;
            let var = (s.1 / n - m * m).max(0.0);
            means[i][k] = m;
            sigma[k].0 += m / N_SENSORS as f64;
            sigma[k].1 += var.sqrt() / N_SENSORS as f64;
        }
    }
    let mut out = base.clone();
    out.response_distance_mm = ds.clone();
    for (i, m) in means.into_iter().enumerate() {
        let mut r = m;
        for k in 1..r.len() {
            r[k] = r[k].min(r[k - 1]);
        }
        // The baseline stays below every response.
        out.readings.baseline = out.readings.baseline.min(*r.last().expect("2 distances"));
        out.sensor[i].response = r;
    }
    let mut pairs: Vec<[f64; 2]> = sigma.into_iter().map(|(m, s)| [m, s]).collect();
    pairs.sort_by(|a, b| a[0].total_cmp(&b[0]));
    pairs.dedup_by(|b, a| b[0] <= a[0]);
    let (spike_prob, spike_sigmas) = base.noise.spikes();
    out.noise = NoiseSpec::Table(NoiseTable {
        sigma: pairs,
        spike_prob,
        spike_sigmas,
    });
    if out.cone.max_range_mm < *ds.last().expect("2 distances") {
        out.cone.max_range_mm = *ds.last().expect("2 distances");
    }
    out.check().map_err(|(field, m)| {
        Error::invalid(
            path,
            format!("the fitted description is not valid: {field}: {m}"),
        )
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    // The fit on the simulator's own table: tests/it/robots.rs (calibrate-ir).

    #[test]
    fn table_errors_name_line_and_column() {
        let e = parse_table(
            "distance_mm,sensor,reading\n10,9,500\n",
            Path::new("t.csv"),
            1023,
        )
        .unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("t.csv") && s.contains('2') && s.contains("sensor"),
            "{s}"
        );
        let e = parse_table("d,sensor,reading\n", Path::new("t.csv"), 1023).unwrap_err();
        assert!(e.to_string().contains("distance_mm"), "{e}");
        let e = parse_table(
            "distance_mm,sensor,reading\n10,1,5000\n",
            Path::new("t.csv"),
            1023,
        )
        .unwrap_err();
        assert!(e.to_string().contains("reading"), "{e}");
    }
}
