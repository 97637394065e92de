//! Geometry on obstacles: ray casting, containment, distance.

use super::shape::{rotation, ShapeKind};

/// Where a ray first meets an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance along the ray, mm.
    pub distance_mm: f64,
    /// Outward unit normal of the surface at the hit.
    pub normal: [f64; 2],
    /// Surface reflectivity (wood = 1.0).
    pub reflectivity: f64,
    /// Index of the obstacle hit in [`crate::world::World::shapes`].
    pub shape: usize,
}

/// A world point in the frame of a box centred at `center` and turned by the angle
/// whose sine and cosine are `s`, `c`.
#[inline]
fn to_box_frame(p: [f64; 2], center: [f64; 2], s: f64, c: f64) -> [f64; 2] {
    let rx = p[0] - center[0];
    let ry = p[1] - center[1];
    [c * rx + s * ry, -s * rx + c * ry]
}

impl ShapeKind {
    /// Distance along the unit ray `origin + t·dir` (t > 0) to the surface and the
    /// outward normal there. A ray starting inside the shape returns `None`.
    pub fn ray_cast(&self, origin: [f64; 2], dir: [f64; 2]) -> Option<(f64, [f64; 2])> {
        match *self {
            ShapeKind::Box {
                center,
                half,
                angle,
            } => {
                let (s, c) = rotation(angle);
                // Ray in the box frame.
                let o = to_box_frame(origin, center, s, c);
                let d = [c * dir[0] + s * dir[1], -s * dir[0] + c * dir[1]];
                let mut t_enter = f64::NEG_INFINITY;
                let mut t_exit = f64::INFINITY;
                let mut axis = 0usize;
                let mut sign = 0.0;
                for a in 0..2 {
                    if d[a].abs() < 1e-12 {
                        if o[a].abs() > half[a] {
                            return None;
                        }
                        continue;
                    }
                    let t1 = (-half[a] - o[a]) / d[a];
                    let t2 = (half[a] - o[a]) / d[a];
                    let (tn, tf, sg) = if t1 < t2 {
                        (t1, t2, -1.0)
                    } else {
                        (t2, t1, 1.0)
                    };
                    if tn > t_enter {
                        t_enter = tn;
                        axis = a;
                        sign = sg;
                    }
                    t_exit = t_exit.min(tf);
                }
                if t_enter > t_exit || t_enter <= 0.0 {
                    return None;
                }
                let n_local = if axis == 0 { [sign, 0.0] } else { [0.0, sign] };
                let normal = [
                    c * n_local[0] - s * n_local[1],
                    s * n_local[0] + c * n_local[1],
                ];
                Some((t_enter, normal))
            }
            ShapeKind::Circle { center, radius } => {
                let ox = origin[0] - center[0];
                let oy = origin[1] - center[1];
                let b = ox * dir[0] + oy * dir[1];
                let cc = ox * ox + oy * oy - radius * radius;
                if cc <= 0.0 {
                    return None;
                }
                let disc = b * b - cc;
                if disc < 0.0 {
                    return None;
                }
                let t = -b - disc.sqrt();
                if t <= 0.0 {
                    return None;
                }
                let px = ox + t * dir[0];
                let py = oy + t * dir[1];
                Some((t, [px / radius, py / radius]))
            }
        }
    }

    /// The point of the shape's surface nearest to `p` (mm), for `p` outside; for `p`
    /// inside a box, `p` itself.
    pub fn nearest_point(&self, p: [f64; 2]) -> [f64; 2] {
        match *self {
            ShapeKind::Box {
                center,
                half,
                angle,
            } => {
                let (s, c) = rotation(angle);
                let q = to_box_frame(p, center, s, c);
                let qx = q[0].clamp(-half[0], half[0]);
                let qy = q[1].clamp(-half[1], half[1]);
                [center[0] + c * qx - s * qy, center[1] + s * qx + c * qy]
            }
            ShapeKind::Circle { center, radius } => {
                let dx = p[0] - center[0];
                let dy = p[1] - center[1];
                let d = dx.hypot(dy);
                if d == 0.0 {
                    [center[0] + radius, center[1]]
                } else {
                    [center[0] + dx * radius / d, center[1] + dy * radius / d]
                }
            }
        }
    }

    /// Signed distance from a point to the surface, mm (negative inside).
    pub fn signed_distance(&self, p: [f64; 2]) -> f64 {
        match *self {
            ShapeKind::Box {
                center,
                half,
                angle,
            } => {
                let (s, c) = rotation(angle);
                let q = to_box_frame(p, center, s, c);
                let qx = q[0].abs() - half[0];
                let qy = q[1].abs() - half[1];
                let outside = qx.max(0.0).hypot(qy.max(0.0));
                let inside = qx.max(qy).min(0.0);
                outside + inside
            }
            ShapeKind::Circle { center, radius } => {
                (p[0] - center[0]).hypot(p[1] - center[1]) - radius
            }
        }
    }

    /// Is the point inside (or on) the shape?
    pub fn contains(&self, p: [f64; 2]) -> bool {
        self.signed_distance(p) <= 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_box_face() {
        let b = ShapeKind::Box {
            center: [100.0, 0.0],
            half: [10.0, 50.0],
            angle: 0.0,
        };
        let (t, n) = b.ray_cast([0.0, 0.0], [1.0, 0.0]).unwrap();
        assert!((t - 90.0).abs() < 1e-9);
        assert!((n[0] + 1.0).abs() < 1e-9 && n[1].abs() < 1e-9);
        assert!(b.ray_cast([0.0, 0.0], [-1.0, 0.0]).is_none());
    }

    #[test]
    fn ray_hits_rotated_box() {
        let b = ShapeKind::Box {
            center: [0.0, 0.0],
            half: [10.0, 10.0],
            angle: std::f64::consts::FRAC_PI_4,
        };
        let (t, n) = b.ray_cast([-50.0, 0.0], [1.0, 0.0]).unwrap();
        assert!((t - (50.0 - 10.0 * 2f64.sqrt())).abs() < 1e-9);
        assert!((n[0] + 0.5f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn ray_hits_circle() {
        let c = ShapeKind::Circle {
            center: [0.0, 50.0],
            radius: 10.0,
        };
        let (t, n) = c.ray_cast([0.0, 0.0], [0.0, 1.0]).unwrap();
        assert!((t - 40.0).abs() < 1e-9 && (n[1] + 1.0).abs() < 1e-9);
    }

    #[test]
    fn faces_of_walls_at_quarter_turns_are_exact() {
        for (from, to) in [
            ([0.0, 0.0], [0.0, 100.0]),
            ([100.0, 0.0], [0.0, 0.0]),
            ([0.0, 100.0], [0.0, 0.0]),
        ] {
            let w = ShapeKind::wall(from, to, 10.0);
            // A point exactly on the face at x = 5 or y = ±5 is inside (on) the wall.
            let on_face = if from[0] == to[0] {
                [5.0, 50.0]
            } else {
                [50.0, 5.0]
            };
            assert_eq!(w.signed_distance(on_face), 0.0, "{from:?}->{to:?}");
        }
    }

    #[test]
    fn signed_distance_box() {
        let b = ShapeKind::Box {
            center: [0.0, 0.0],
            half: [10.0, 5.0],
            angle: 0.0,
        };
        assert!((b.signed_distance([20.0, 0.0]) - 10.0).abs() < 1e-9);
        assert!((b.signed_distance([0.0, 0.0]) + 5.0).abs() < 1e-9);
        assert!((b.signed_distance([13.0, 9.0]) - 5.0).abs() < 1e-9);
    }
}
