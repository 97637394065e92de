//! The one place for gridfuse's limits: how much memory a command may plan to use,
//! how large a map, a run, a world or a log line may be, and the ranges numbers read
//! from files and options must lie in.
//!
//! Every command estimates what it will allocate **before** allocating it and refuses
//! with a message that names the option or field, the value, the limit and how to
//! raise it (see [`MemoryBudget::check`]). Sizes are derived with checked or saturating
//! arithmetic ([`cells`], [`bytes`]), so no input reaches an overflow.
//!
//! | limit | default | raise with |
//! |---|---|---|
//! | memory a command plans to use | 4 GiB ([`DEFAULT_MAX_MEMORY`]) | `--max-memory SIZE` |
//! | cells per map | 400 M ([`MAX_MAP_CELLS`]) | fixed |
//! | GPU memory one batch of maps may take | 1 GiB (`gpu::mapper::DEFAULT_MAX_GPU_BYTES`) | `--max-gpu-mb` (`map`, `fuse`, `batch`, `bench`); bigger batches are split |
//! | stops per run | 10 M ([`MAX_STOPS`]) | fixed |
//! | motion steps per stop | 10 000 ([`MAX_STEPS_PER_STOP`]) | fixed |
//! | obstacles per world | 200 000 ([`MAX_OBSTACLES`]) | fixed |
//! | world side | 100 m ([`MAX_WORLD_MM`]) | fixed |
//! | positions in files, map origin | ±1 km ([`MAX_COORD_MM`]) | fixed |
//! | headings in files | ±1e9° ([`MAX_ANGLE_DEG`]) | fixed |
//! | world, model, calibration, metrics file | 16 MiB ([`MAX_INPUT_FILE_BYTES`]) | fixed |
//! | line of a run log | 1 MiB ([`MAX_LOG_LINE_BYTES`]) | fixed |
//! | figure text scale | 1..=16 ([`MAX_TEXT_SCALE`]) | fixed |
//! | `bench --runs` | 1..=1000 ([`MAX_BENCH_RUNS`]) | fixed |
//! | `--pim-k` | 0.1..=10 ([`PIM_K_RANGE`]) | fixed |
//! | `--eps` | 1e-6..0.5 ([`EPS_RANGE`]) | fixed |
//! | model `radius_mm` | 1..=1000 mm ([`ISM_RADIUS_RANGE_MM`]) | fixed |
//! | E_d, E_b (calibration files, `--ed`, `--eb`) | 0.5..=2 ([`WHEEL_RATIO_RANGE`]) | fixed |
//! | reflectivity of a material | (0, 100] ([`MAX_REFLECTIVITY`]) | fixed |
//! | model weights and biases | ±1e4 ([`MAX_WEIGHT`]) | fixed |
//!
//! The fixed ones keep numbers where the simulator and the f32 maps stay exact and
//! finite (a 1 km coordinate still has 0.06 mm steps in f32; J-sums of 10 M stops at
//! `--pim-k 10` stay far below f32's maximum), or bound work that has no use beyond
//! them; change them here if a real need arises.

use std::io::Read;
use std::path::Path;

use crate::{Error, Result};

/// Memory a command may plan to use unless `--max-memory` says otherwise: 4 GiB.
pub const DEFAULT_MAX_MEMORY: u64 = 4 << 30;
/// Cells in one map (the GPU indexes cells with 32-bit integers; the CPU path keeps
/// the same limit so both accept the same maps).
pub const MAX_MAP_CELLS: u64 = 400_000_000;
/// Stops in one run (simulated, recorded or benchmarked).
pub const MAX_STOPS: u64 = 10_000_000;
/// Motion steps between two stops.
pub const MAX_STEPS_PER_STOP: u64 = 10_000;
/// Obstacles (walls, rectangles, circles) in one world.
pub const MAX_OBSTACLES: usize = 200_000;
/// Longest side of a world, mm (100 m: a Khepera arena is a metre or two).
pub const MAX_WORLD_MM: f64 = 100_000.0;
/// Largest |coordinate| of a position in a file or of a map origin, mm (1 km).
pub const MAX_COORD_MM: f64 = 1_000_000.0;
/// Largest |heading| in a file, degrees.
pub const MAX_ANGLE_DEG: f64 = 1e9;
/// Largest world, model, calibration or metrics file read whole, bytes.
pub const MAX_INPUT_FILE_BYTES: u64 = 16 << 20;
/// Longest line of a run log, bytes (a stop with 10 readings is about 500).
pub const MAX_LOG_LINE_BYTES: usize = 1 << 20;
/// Largest text scale of a figure (font pixel size in image pixels).
pub const MAX_TEXT_SCALE: usize = 16;
/// Most timed runs of `bench`.
pub const MAX_BENCH_RUNS: usize = 1000;
/// pim-power's exponent k: [min, max].
pub const PIM_K_RANGE: (f32, f32) = (0.1, 10.0);
/// The input clamp ε: [min, max) (1e-6 keeps J(ε) finite for every rule at any k).
pub const EPS_RANGE: (f32, f32) = (1e-6, 0.5);
/// The inverse sensor model's local-map radius R, mm: [min, max].
pub const ISM_RADIUS_RANGE_MM: (f32, f32) = (1.0, 1000.0);
/// E_d and E_b (true or believed): [min, max].
pub const WHEEL_RATIO_RANGE: (f64, f64) = (0.5, 2.0);
/// Largest |weight| or |bias| of the inverse sensor model (trained ones stay below
/// 20; with inputs in [0, 1] the network's sums then stay finite in f32).
pub const MAX_WEIGHT: f64 = 1e4;
/// Largest reflectivity of a material, relative to wood.
pub const MAX_REFLECTIVITY: f64 = 100.0;

/// `--max-memory SIZE`: the memory budget of a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct MemoryArg {
    /// Memory this command may plan to use (e.g. 512MiB, 8GiB, 2000000000); larger
    /// jobs are refused before they start.
    #[cfg_attr(
        feature = "cli",
        arg(long, value_name = "SIZE", default_value = "4GiB", value_parser = parse_bytes)
    )]
    pub max_memory: u64,
}

impl MemoryArg {
    /// The budget.
    pub fn budget(&self) -> MemoryBudget {
        MemoryBudget::new(self.max_memory)
    }
}

impl Default for MemoryArg {
    fn default() -> Self {
        MemoryArg {
            max_memory: DEFAULT_MAX_MEMORY,
        }
    }
}

/// How much memory a command may plan to use, bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryBudget {
    /// The budget, bytes.
    pub bytes: u64,
}

impl Default for MemoryBudget {
    fn default() -> Self {
        MemoryBudget::new(DEFAULT_MAX_MEMORY)
    }
}

impl MemoryBudget {
    /// A budget of `bytes`.
    pub fn new(bytes: u64) -> Self {
        MemoryBudget { bytes }
    }

    /// Refuses an estimate above the budget: `what` says what needs it (naming the
    /// option or field and its value), `hint` how else to make it smaller.
    pub fn check(&self, what: &str, estimate: u64, hint: &str) -> Result<()> {
        if estimate <= self.bytes {
            return Ok(());
        }
        let hint = if hint.is_empty() {
            String::new()
        } else {
            format!(", or {hint}")
        };
        let (mut need, mut have) = (human(estimate), human(self.bytes));
        if need == have {
            need = format!("{estimate} bytes");
            have = format!("{} bytes", self.bytes);
        }
        Err(Error::Usage(format!(
            "{what} needs about {need} of memory, more than the limit of {have} \
             (--max-memory); raise it with --max-memory SIZE{hint}"
        )))
    }
}

/// Bytes per map cell a mapping job keeps per variant (J-sums and probabilities, f32).
pub const MAP_BYTES_PER_CELL_PER_VARIANT: u64 = 8;
/// Bytes per map cell a mapping job without a world needs once, whatever the
/// variants: the observed mask, the GPU's copies of the map (device buffer and
/// read-back, host memory on lavapipe) and the image rows while writing.
pub const MAP_BYTES_PER_CELL_ONCE: u64 = 16;
/// The same with a world: also the truth raster and the metrics (a distance transform
/// in f64, the evaluation region, the sorted (p, truth) pairs of ROC AUC). Measured
/// peaks stay below the estimate (docs/limits.md).
pub const MAP_BYTES_PER_CELL_WITH_WORLD: u64 = 80;
/// Bytes per map cell per variant of the figure of `--fusion all` (one grey panel
/// each, the figure, its PNG rows).
pub const MAP_BYTES_PER_CELL_FIGURE: u64 = 3;
/// What every command needs besides its data: the program, its libraries and the GPU
/// driver when one is opened.
pub const BASE_BYTES: u64 = 64 << 20;
/// Bytes a simulated stop takes in memory (the log record with 10 readings).
pub const SIM_BYTES_PER_STOP: u64 = 512;
/// Bytes a simulated motion step takes (the true path, kept for coverage).
pub const SIM_BYTES_PER_STEP: u64 = 24;

/// Estimated peak memory of mapping `variants` maps of `cols × rows` cells, with or
/// without a world for the metrics, bytes (saturating).
pub fn map_job_bytes(cols: usize, rows: usize, variants: usize, with_world: bool) -> u64 {
    let n = cells(cols, rows);
    let v = variants.max(1) as u64;
    let mut per_cell = v * MAP_BYTES_PER_CELL_PER_VARIANT
        + if with_world {
            MAP_BYTES_PER_CELL_WITH_WORLD
        } else {
            MAP_BYTES_PER_CELL_ONCE
        };
    if v > 1 {
        per_cell += (v + 1) * MAP_BYTES_PER_CELL_FIGURE;
    }
    BASE_BYTES.saturating_add(n.saturating_mul(per_cell))
}

/// Estimated memory of a simulated run of `stops` stops of `steps_per_stop` steps
/// (its log and its true path), bytes (saturating).
pub fn simulation_bytes(stops: usize, steps_per_stop: usize) -> u64 {
    let stops = stops as u64;
    stops
        .saturating_mul(SIM_BYTES_PER_STOP)
        .saturating_add(bytes(&[stops, steps_per_stop as u64, SIM_BYTES_PER_STEP]))
}

/// Refuses a simulated run beyond the fixed limits on stops and steps per stop.
pub fn check_run(stops: usize, steps_per_stop: usize) -> Result<()> {
    check_count("--stops", stops as u64, MAX_STOPS)?;
    check_count(
        "--steps-per-stop",
        steps_per_stop as u64,
        MAX_STEPS_PER_STOP,
    )
}

/// `a · b · …` with saturation at `u64::MAX` (sizes derived from inputs never wrap).
pub fn bytes(factors: &[u64]) -> u64 {
    factors.iter().fold(1u64, |acc, &f| acc.saturating_mul(f))
}

/// The cells of a `cols × rows` map, saturating.
pub fn cells(cols: usize, rows: usize) -> u64 {
    (cols as u64).saturating_mul(rows as u64)
}

/// Cells along one side: `ceil(extent / cell)`, as an exact count when it is
/// at most [`MAX_MAP_CELLS`], else `None` (also for non-finite or non-positive input).
pub fn cells_along(extent_mm: f64, cell_mm: f64) -> Option<usize> {
    let n = (extent_mm / cell_mm).ceil();
    (n.is_finite() && n >= 1.0 && n <= MAX_MAP_CELLS as f64).then_some(n as usize)
}

/// Refuses a map of `cols × rows` cells beyond [`MAX_MAP_CELLS`]; `what` names the
/// option(s) that made the size.
pub fn check_map_cells(what: &str, cols: usize, rows: usize) -> Result<()> {
    let n = cells(cols, rows);
    if cols == 0 || rows == 0 {
        return Err(Error::Usage(format!("{what} gives an empty map")));
    }
    if n > MAX_MAP_CELLS {
        return Err(Error::Usage(format!(
            "{what} gives {cols}x{rows} = {n} cells, more than the limit of {MAX_MAP_CELLS} cells per map \
             (a fixed limit: use larger cells with --cell-mm or a smaller --size)"
        )));
    }
    Ok(())
}

/// Refuses a count above a fixed limit, naming the option or field.
pub fn check_count(what: &str, value: u64, max: u64) -> Result<()> {
    if value > max {
        return Err(Error::Usage(format!(
            "{what} {value} is more than the limit of {max} (a fixed limit of gridfuse)"
        )));
    }
    Ok(())
}

/// Refuses a value outside `[lo, hi]` (or not finite), naming the option or field.
pub fn check_range(what: &str, value: f64, lo: f64, hi: f64) -> Result<()> {
    if !(value.is_finite() && value >= lo && value <= hi) {
        return Err(Error::Usage(format!(
            "{what} must be a finite number in [{lo}, {hi}], got {}",
            num(value)
        )));
    }
    Ok(())
}

/// A number for messages: plain when moderate, in e-notation when tiny or huge
/// (`1e308`, not 309 digits).
pub fn num(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e15).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// [`num`] for an f32 (its own shortest digits, not those of its f64 widening).
pub fn num32(v: f32) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e15).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Bytes as a short human string: `4.0 GiB`, `512.0 MiB`, `17 B`.
pub fn human(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    if bytes < 1024 {
        return format!("{bytes} B");
    }
    let mut v = bytes as f64 / 1024.0;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {}", UNITS[u])
}

/// Largest map cell edge, mm (10 m: a cell larger than any world a Khepera maps).
pub const MAX_CELL_MM: f32 = 10_000.0;

/// A command-line number (`f64`): finite, and written so (`nan`, `inf` refused; a
/// value beyond f64's range, which Rust reads as infinity, too). For clap's
/// `value_parser`, so that a bad value exits with status 2 like any unparsable one.
pub fn parse_finite_f64(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if !v.is_finite() {
        return Err(
            if s.trim().to_ascii_lowercase().contains("inf") || v.is_nan() {
                format!("{s:?} is not a finite number")
            } else {
                format!("{s} is beyond the range of numbers gridfuse reads (±1.8e308)")
            },
        );
    }
    Ok(v)
}

/// [`parse_finite_f64`] for an `f32` option: also refused when beyond f32's range
/// (±3.4e38), instead of being read as infinity.
pub fn parse_finite_f32(s: &str) -> std::result::Result<f32, String> {
    let v = parse_finite_f64(s)?;
    let f = v as f32;
    if !f.is_finite() {
        return Err(format!(
            "{} is beyond the range of this option's 32-bit numbers (±3.4e38)",
            num(v)
        ));
    }
    Ok(f)
}

/// `--cell-mm`, mm: finite, > 0 and at most [`MAX_CELL_MM`].
pub fn parse_cell_mm(s: &str) -> std::result::Result<f32, String> {
    let v = parse_finite_f32(s)?;
    if v <= 0.0 {
        return Err(format!("--cell-mm must be positive, got {}", num32(v)));
    }
    if v > MAX_CELL_MM {
        return Err(format!(
            "--cell-mm must be at most {} mm (a fixed limit of gridfuse), got {}",
            num32(MAX_CELL_MM),
            num32(v)
        ));
    }
    Ok(v)
}

/// Parses a size: a number of bytes with an optional unit K, M, G, T (powers of 1024;
/// `KiB`, `KB`, `k` and so on are the same), e.g. `4GiB`, `512M`, `1.5G`, `100000`.
pub fn parse_bytes(s: &str) -> std::result::Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let mult: u64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        "t" | "tb" | "tib" => 1 << 40,
        other => return Err(format!("{s:?}: unknown unit {other:?} (use K, M, G or T)")),
    };
    let v: f64 = num
        .parse()
        .map_err(|_| format!("{s:?}: expected a size such as 4GiB, 512M or 1000000"))?;
    let b = v * mult as f64;
    if !(b.is_finite() && b >= 1.0 && b < u64::MAX as f64) {
        return Err(format!("{s:?}: a size must be at least 1 byte"));
    }
    Ok(b as u64)
}

/// Largest manifest or batch summary file, bytes (read whole).
pub const MAX_LIST_FILE_BYTES: u64 = 1 << 30;

/// Opens an input file for reading. Without `streams`, only a regular file (after
/// symbolic links) is opened: a FIFO is opened without blocking and refused, a device
/// or folder refused, each naming what it is, so a job never waits on a pipe with no
/// writer. With `streams` (inputs documented to take a pipe, e.g. `fuse --log`), FIFOs
/// and character devices are read too (the callers bound the bytes).
pub fn open_input(path: &Path, streams: bool) -> Result<std::fs::File> {
    let mut o = std::fs::OpenOptions::new();
    o.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        o.custom_flags(libc::O_NONBLOCK);
    }
    let f = o.open(path).map_err(|e| Error::io(path, e))?;
    let m = f.metadata().map_err(|e| Error::io(path, e))?;
    if !m.is_file() {
        #[cfg(unix)]
        let stream = {
            use std::os::unix::fs::FileTypeExt;
            m.file_type().is_fifo() || m.file_type().is_char_device()
        };
        #[cfg(not(unix))]
        let stream = false;
        if !(streams && stream) {
            return Err(Error::invalid(
                path,
                format!(
                    "is {}: expected a regular file",
                    crate::output::manifest::kind_name(&m.file_type())
                ),
            ));
        }
    }
    #[cfg(unix)]
    {
        // Blocking reads from here on (a pipe's writer may be slower than us).
        use std::os::unix::io::AsRawFd;
        // SAFETY: fcntl on a descriptor this `File` owns.
        unsafe {
            let fd = f.as_raw_fd();
            let flags = libc::fcntl(fd, libc::F_GETFL);
            if flags >= 0 {
                libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK);
            }
        }
    }
    Ok(f)
}

/// Reads a whole regular file ([`open_input`]) of at most `max_bytes`, refusing a
/// larger one before reading past the limit. `what` names the kind of file in the
/// message. Errors name the file.
pub fn read_input(path: &Path, max_bytes: u64, what: &str) -> Result<Vec<u8>> {
    let f = open_input(path, false)?;
    let mut buf = Vec::new();
    f.take(max_bytes.saturating_add(1))
        .read_to_end(&mut buf)
        .map_err(|e| Error::io(path, e))?;
    if buf.len() as u64 > max_bytes {
        return Err(Error::invalid(
            path,
            format!(
                "larger than the limit of {} for {what} (a fixed limit of gridfuse)",
                human(max_bytes)
            ),
        ));
    }
    Ok(buf)
}

/// [`read_input`] as UTF-8 text.
pub fn read_input_text(path: &Path, max_bytes: u64, what: &str) -> Result<String> {
    String::from_utf8(read_input(path, max_bytes, what)?).map_err(|e| {
        Error::invalid(
            path,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// Reads a whole file (world, model, calibration, metrics) as text: a regular file
/// of at most [`MAX_INPUT_FILE_BYTES`], refused before reading past the limit (so
/// `/dev/zero`, a FIFO or a huge file cannot hang the program or eat the memory).
/// Errors name the file.
pub fn read_text_file(path: &Path) -> Result<String> {
    read_input_text(path, MAX_INPUT_FILE_BYTES, "this kind of file")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_bytes("4GiB"), Ok(4 << 30));
        assert_eq!(parse_bytes("512M"), Ok(512 << 20));
        assert_eq!(parse_bytes("1.5g"), Ok(3 << 29));
        assert_eq!(parse_bytes("1000"), Ok(1000));
        assert!(parse_bytes("0").is_err());
        assert!(parse_bytes("-5G").is_err());
        assert!(parse_bytes("5X").is_err());
        assert!(parse_bytes("1e30T").is_err());
        assert!(parse_bytes("").is_err());
    }

    #[test]
    fn arithmetic_saturates() {
        assert_eq!(cells(usize::MAX, usize::MAX), u64::MAX);
        assert_eq!(bytes(&[u64::MAX, 8]), u64::MAX);
        assert_eq!(cells_along(1e30, 1.0), None);
        assert_eq!(cells_along(f64::NAN, 1.0), None);
        assert_eq!(cells_along(800.0, 1.0), Some(800));
        assert_eq!(cells_along(800.0, 3.0), Some(267));
    }

    #[test]
    fn budget_message_names_option_value_limit_and_raise() {
        let e = MemoryBudget::new(1 << 30)
            .check("--size 100000x100000", 40 << 30, "use larger cells")
            .unwrap_err()
            .to_string();
        for want in [
            "--size 100000x100000",
            "40.0 GiB",
            "1.0 GiB",
            "--max-memory",
            "larger cells",
        ] {
            assert!(e.contains(want), "{e}");
        }
        assert!(MemoryBudget::new(100).check("x", 100, "").is_ok());
    }
}
