//! Numbers from the paper and our own choices, in one place, each with its source.

/// Robot body radius, mm (paper §II: 58 mm diameter).
pub const ROBOT_RADIUS_MM: f64 = 29.0;
/// Nominal wheelbase b, mm (paper §II: wheels 53 mm apart).
pub const WHEELBASE_MM: f64 = 53.0;
/// Encoder resolution, mm per count (paper §II: 1/12 mm; §IV-B "approximately 0.08 mm").
pub const MM_PER_COUNT: f64 = 1.0 / 12.0;
/// Largest proximity reading (paper §II: integers 0..1023).
pub const IR_MAX: u16 = 1023;
/// Number of IR sensors.
pub const N_SENSORS: usize = 8;
/// Readings averaged per stop (paper §V: 10 measurements).
pub const READINGS_PER_STOP: usize = 10;

/// Sensor position angles on the body edge, degrees CCW from forward (docs/FORMATS.md, sensor order).
pub const SENSOR_POSITION_DEG: [f64; N_SENSORS] =
    [68.0, 43.0, 13.0, -13.0, -43.0, -68.0, -158.0, 158.0];
/// Sensor pointing directions, degrees CCW from forward (docs/FORMATS.md, sensor order).
pub const SENSOR_DIRECTION_DEG: [f64; N_SENSORS] =
    [90.0, 45.0, 0.0, 0.0, -45.0, -90.0, 180.0, 180.0];

/// Local-map radius R, mm: about 56 mm sensor range + 29 mm robot radius (docs/FORMATS.md, inverse sensor model).
pub const ISM_RADIUS_MM: f32 = 85.0;
/// Hidden units of the inverse sensor model (paper Fig. 6: 12-10-1).
pub const ISM_HIDDEN: usize = 10;
/// Inputs of the inverse sensor model: 8 sensors + x, y, ρ, φ.
pub const ISM_INPUTS: usize = 12;
/// Training positions (paper §V: N = 78).
pub const TRAINING_POSITIONS: usize = 78;
/// Headings per training position (paper §V: 5° steps).
pub const TRAINING_HEADINGS: usize = 72;
/// Target block MSE (paper §V: 0.03).
pub const TARGET_MSE: f64 = 0.03;

/// Default global map: 800 × 800 cells (paper §VI) of 1 mm (our choice).
pub const MAP_CELLS: usize = 800;
/// Default cell size, mm.
pub const MAP_CELL_MM: f32 = 1.0;
/// Default fusion input clamp ε (docs/quality.md).
pub const FUSION_EPS: f32 = 0.001;
/// Default number of stops (paper §VI: 1000 iterations).
pub const DEFAULT_STOPS: usize = 1000;

/// Paper Table I distances, mm.
pub const TABLE1_DISTANCE_MM: [f64; 13] = [
    10., 15., 20., 25., 30., 35., 40., 45., 50., 55., 60., 65., 70.,
];
/// Paper Table I, sensor 2 (index 1) mean.
pub const TABLE1_S2_MEAN: [f64; 13] = [
    1023.0, 1023.0, 1023.0, 935.0, 629.8, 425.2, 291.9, 186.9, 103.3, 54.3, 10.0, 0.1, 0.0,
];
/// Paper Table I, sensor 2 σ.
pub const TABLE1_S2_STD: [f64; 13] = [
    0.0, 0.0, 0.0, 8.6, 12.5, 6.9, 8.1, 7.7, 6.4, 9.8, 9.4, 0.3, 0.2,
];
/// Paper Table I, sensor 7 (index 6) mean.
pub const TABLE1_S7_MEAN: [f64; 13] = [
    1023.0, 1023.0, 1012.4, 617.6, 397.8, 245.6, 141.9, 72.3, 17.7, 0.1, 0.1, 0.1, 0.1,
];
/// Paper Table I, sensor 7 σ.
pub const TABLE1_S7_STD: [f64; 13] = [
    0.0, 0.0, 14.1, 13.0, 9.3, 9.1, 8.1, 7.7, 7.9, 0.5, 0.3, 0.2, 0.2,
];
/// Paper Table I, mean σ over all 8 sensors.
pub const TABLE1_ALL_STD: [f64; 13] = [
    0.0, 0.0, 4.9, 12.4, 10.0, 7.9, 7.5, 5.5, 5.5, 4.6, 2.4, 0.5, 0.2,
];
