//! The ROS 2 messages gridfuse imports, decoded from (and encoded to) CDR:
//! `sensor_msgs/msg/Range`, `nav_msgs/msg/Odometry` (its pose) and
//! `tf2_msgs/msg/TFMessage`.

use crate::rosbag::cdr::{CdrError, CdrReader, CdrWriter};

/// `sensor_msgs/msg/Range`.
pub const RANGE_TYPE: &str = "sensor_msgs/msg/Range";
/// `nav_msgs/msg/Odometry`.
pub const ODOMETRY_TYPE: &str = "nav_msgs/msg/Odometry";
/// `tf2_msgs/msg/TFMessage`.
pub const TF_TYPE: &str = "tf2_msgs/msg/TFMessage";

/// `std_msgs/msg/Header`: stamp (ns) and frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// The stamp, ns since the epoch (or since the simulation's start).
    pub stamp_ns: i64,
    /// The frame id.
    pub frame_id: String,
}

fn read_header(r: &mut CdrReader) -> Result<Header, CdrError> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    Ok(Header {
        stamp_ns: i64::from(sec) * 1_000_000_000 + i64::from(nanosec),
        frame_id,
    })
}

fn write_header(w: &mut CdrWriter, h: &Header) {
    w.i32(h.stamp_ns.div_euclid(1_000_000_000) as i32)
        .u32(h.stamp_ns.rem_euclid(1_000_000_000) as u32)
        .string(&h.frame_id);
}

/// `sensor_msgs/msg/Range` (REP 117: +∞ nothing detected, −∞ too close).
#[derive(Debug, Clone, PartialEq)]
pub struct Range {
    /// Header.
    pub header: Header,
    /// 0 ultrasound, 1 infrared.
    pub radiation_type: u8,
    /// Field of view, rad.
    pub field_of_view: f32,
    /// Shortest valid range, m.
    pub min_range: f32,
    /// Longest valid range, m.
    pub max_range: f32,
    /// The range, m.
    pub range: f32,
}

impl Range {
    /// Decodes one message.
    pub fn decode(data: &[u8]) -> Result<Range, CdrError> {
        let mut r = CdrReader::new(data)?;
        Ok(Range {
            header: read_header(&mut r)?,
            radiation_type: r.u8("radiation_type")?,
            field_of_view: r.f32("field_of_view")?,
            min_range: r.f32("min_range")?,
            max_range: r.f32("max_range")?,
            range: r.f32("range")?,
        })
    }

    /// Encodes it (little-endian CDR).
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        write_header(&mut w, &self.header);
        w.u8(self.radiation_type)
            .f32(self.field_of_view)
            .f32(self.min_range)
            .f32(self.max_range)
            .f32(self.range);
        w.finish()
    }
}

/// A planar pose from a ROS pose: x, y (m) and the yaw of the quaternion (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPose {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Yaw, rad (counter-clockwise about z, REP 103).
    pub yaw_rad: f64,
}

fn read_pose(r: &mut CdrReader, what: &str) -> Result<PlanarPose, CdrError> {
    let x = r.f64(&format!("{what}.position.x"))?;
    let y = r.f64(&format!("{what}.position.y"))?;
    let _z = r.f64(&format!("{what}.position.z"))?;
    let qx = r.f64(&format!("{what}.orientation.x"))?;
    let qy = r.f64(&format!("{what}.orientation.y"))?;
    let qz = r.f64(&format!("{what}.orientation.z"))?;
    let qw = r.f64(&format!("{what}.orientation.w"))?;
    Ok(PlanarPose {
        x_m: x,
        y_m: y,
        yaw_rad: yaw(qx, qy, qz, qw),
    })
}

/// The yaw of a unit quaternion, rad.
pub fn yaw(x: f64, y: f64, z: f64, w: f64) -> f64 {
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

fn write_pose(w: &mut CdrWriter, p: &PlanarPose) {
    let (s, c) = (0.5 * p.yaw_rad).sin_cos();
    w.f64(p.x_m)
        .f64(p.y_m)
        .f64(0.0)
        .f64(0.0)
        .f64(0.0)
        .f64(s)
        .f64(c);
}

/// `nav_msgs/msg/Odometry`, its header, child frame and pose (the twist is not read).
#[derive(Debug, Clone, PartialEq)]
pub struct Odometry {
    /// Header (the parent frame, REP 105: `odom`).
    pub header: Header,
    /// The child frame (`base_link`).
    pub child_frame_id: String,
    /// The pose of the child in the parent frame.
    pub pose: PlanarPose,
}

impl Odometry {
    /// Decodes one message.
    pub fn decode(data: &[u8]) -> Result<Odometry, CdrError> {
        let mut r = CdrReader::new(data)?;
        let header = read_header(&mut r)?;
        let child_frame_id = r.string("child_frame_id")?;
        let pose = read_pose(&mut r, "pose.pose")?;
        Ok(Odometry {
            header,
            child_frame_id,
            pose,
        })
    }

    /// Encodes it (zero covariances and twist).
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        write_header(&mut w, &self.header);
        w.string(&self.child_frame_id);
        write_pose(&mut w, &self.pose);
        for _ in 0..36 {
            w.f64(0.0);
        }
        for _ in 0..6 + 36 {
            w.f64(0.0);
        }
        w.finish()
    }
}

/// One `geometry_msgs/msg/TransformStamped` of a `TFMessage`.
#[derive(Debug, Clone, PartialEq)]
pub struct Transform {
    /// Header (the parent frame).
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent frame.
    pub pose: PlanarPose,
}

/// Decodes a `tf2_msgs/msg/TFMessage`.
pub fn decode_tf(data: &[u8]) -> Result<Vec<Transform>, CdrError> {
    let mut r = CdrReader::new(data)?;
    let n = r.count("transforms", 60)?;
    (0..n)
        .map(|_| {
            let header = read_header(&mut r)?;
            let child_frame_id = r.string("child_frame_id")?;
            let pose = read_pose(&mut r, "transform")?;
            Ok(Transform {
                header,
                child_frame_id,
                pose,
            })
        })
        .collect()
}

/// Encodes a `tf2_msgs/msg/TFMessage`.
pub fn encode_tf(transforms: &[Transform]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.u32(transforms.len() as u32);
    for t in transforms {
        write_header(&mut w, &t.header);
        w.string(&t.child_frame_id);
        write_pose(&mut w, &t.pose);
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip_and_truncation_is_an_error() {
        // Frame names of every length: a string's bytes are not aligned.
        let h = Header {
            stamp_ns: 12_345_678_901,
            frame_id: "odom".into(),
        };
        let r = Range {
            header: h.clone(),
            radiation_type: 1,
            field_of_view: 0.26,
            min_range: 0.005,
            max_range: 0.07,
            range: 0.031,
        };
        assert_eq!(Range::decode(&r.encode()).unwrap(), r);
        let o = Odometry {
            header: Header {
                frame_id: "odom".into(),
                ..h.clone()
            },
            child_frame_id: "base_link".into(),
            pose: PlanarPose {
                x_m: 0.25,
                y_m: -0.5,
                yaw_rad: 2.5,
            },
        };
        let back = Odometry::decode(&o.encode()).unwrap();
        assert_eq!(back.header, o.header);
        assert!((back.pose.yaw_rad - 2.5).abs() < 1e-12 && back.pose.x_m == 0.25);
        let t = Transform {
            header: o.header.clone(),
            child_frame_id: "base_link".into(),
            pose: o.pose,
        };
        let tf = decode_tf(&encode_tf(&[t.clone(), t.clone()])).unwrap();
        assert_eq!(tf.len(), 2);
        let bytes = r.encode();
        let e = Range::decode(&bytes[..bytes.len() - 2]).unwrap_err();
        assert!(e.0.contains("range"), "{e}");
    }
}
