//! Obstacles: oriented boxes (walls and rectangles) and circles.

/// What an obstacle is, geometrically.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShapeKind {
    /// A box centred at `center` with half-extents `half` (mm) along its own axes,
    /// turned by `angle` radians CCW. Walls are boxes around their segment.
    Box {
        /// Centre, mm.
        center: [f64; 2],
        /// Half-extents along the box's own axes, mm.
        half: [f64; 2],
        /// Rotation, radians CCW.
        angle: f64,
    },
    /// A disc.
    Circle {
        /// Centre, mm.
        center: [f64; 2],
        /// Radius, mm.
        radius: f64,
    },
}

/// One obstacle with its surface reflectivity (relative to wood = 1.0).
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    /// The geometry.
    pub kind: ShapeKind,
    /// Reflectivity relative to light-grey wood (Table I) = 1.0.
    pub reflectivity: f64,
    /// Where it came from, for messages (`wall[0]`, `rect[2]`, `circle[1]`).
    pub label: String,
}

impl ShapeKind {
    /// A wall: the segment `from`–`to` thickened to `thickness` mm, with square caps
    /// of half the thickness so that walls meeting at a corner close it.
    pub fn wall(from: [f64; 2], to: [f64; 2], thickness: f64) -> Self {
        let dx = to[0] - from[0];
        let dy = to[1] - from[1];
        let len = dx.hypot(dy);
        ShapeKind::Box {
            center: [(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0],
            half: [len / 2.0 + thickness / 2.0, thickness / 2.0],
            angle: dy.atan2(dx),
        }
    }

    /// Axis-aligned bounding box `[xmin, ymin, xmax, ymax]`, mm.
    pub fn bounds(&self) -> [f64; 4] {
        match *self {
            ShapeKind::Box {
                center,
                half,
                angle,
            } => {
                let (s, c) = rotation(angle);
                let ex = (c * half[0]).abs() + (s * half[1]).abs();
                let ey = (s * half[0]).abs() + (c * half[1]).abs();
                [
                    center[0] - ex,
                    center[1] - ey,
                    center[0] + ex,
                    center[1] + ey,
                ]
            }
            ShapeKind::Circle { center, radius } => [
                center[0] - radius,
                center[1] - radius,
                center[0] + radius,
                center[1] + radius,
            ],
        }
    }
}

/// sin and cos of a box's angle, with quarter turns exact: `cos(π/2)` is 6e-17 in
/// floating point, which would put points on the faces of vertical walls a hair
/// outside them (and those of horizontal ones inside), making rasters lopsided.
#[inline]
pub fn rotation(angle: f64) -> (f64, f64) {
    let (mut s, mut c) = angle.sin_cos();
    if s.abs() < 1e-12 {
        s = 0.0;
        c = c.signum();
    } else if c.abs() < 1e-12 {
        c = 0.0;
        s = s.signum();
    }
    (s, c)
}
