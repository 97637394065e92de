//! Reading (and writing) rosbag2 bags: MCAP (`.mcap`) and SQLite (`.db3`), a bag folder
//! (`metadata.yaml` beside its files) or one file.

use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// Largest bag gridfuse reads, bytes (all of its files together).
pub const MAX_BAG_BYTES: u64 = 4 << 30;

/// One message of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    /// Topic name.
    pub topic: String,
    /// Message type (`sensor_msgs/msg/Range`).
    pub type_name: String,
    /// When the recorder received it, ns.
    pub log_time_ns: i64,
    /// The serialised message (CDR).
    pub data: Vec<u8>,
}

/// A bag's storage format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BagFormat {
    /// MCAP.
    Mcap,
    /// SQLite 3 (`.db3`).
    Sqlite,
}

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// The bag's files: the `.mcap`/`.db3` files of a folder, in name order, or the file.
pub fn bag_files(path: &Path) -> Result<Vec<(PathBuf, BagFormat)>> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    let candidates: Vec<PathBuf> = if meta.is_dir() {
        let mut v: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| Error::io(path, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("mcap" | "db3")))
            .collect();
        v.sort();
        v
    } else {
        vec![path.to_path_buf()]
    };
    if candidates.is_empty() {
        return Err(Error::invalid(
            path,
            "no .mcap or .db3 file in the bag folder",
        ));
    }
    let mut total = 0u64;
    let mut out = Vec::new();
    for p in candidates {
        let len = std::fs::metadata(&p).map_err(|e| Error::io(&p, e))?.len();
        total = total.saturating_add(len);
        if total > MAX_BAG_BYTES {
            return Err(Error::invalid(
                &p,
                format!(
                    "the bag is larger than {} GiB (a fixed limit of gridfuse): import it in parts",
                    MAX_BAG_BYTES >> 30
                ),
            ));
        }
        let mut head = [0u8; 16];
        let n = {
            use std::io::Read;
            let mut f = std::fs::File::open(&p).map_err(|e| Error::io(&p, e))?;
            f.read(&mut head).map_err(|e| Error::io(&p, e))?
        };
        let format = if head[..n].starts_with(MCAP_MAGIC) {
            BagFormat::Mcap
        } else if head[..n].starts_with(SQLITE_MAGIC) {
            BagFormat::Sqlite
        } else if n == 0 {
            return Err(Error::invalid(&p, "empty file: not a bag"));
        } else {
            return Err(Error::invalid(
                &p,
                "neither MCAP nor SQLite 3: not a rosbag2 file",
            ));
        };
        out.push((p, format));
    }
    Ok(out)
}

/// Every message of the bag at `path` (a folder or one file), in storage order.
pub fn read_bag(path: &Path) -> Result<Vec<BagMessage>> {
    let mut out = Vec::new();
    for (p, format) in bag_files(path)? {
        match format {
            BagFormat::Mcap => read_mcap(&p, &mut out)?,
            BagFormat::Sqlite => read_sqlite(&p, &mut out)?,
        }
    }
    Ok(out)
}

fn read_mcap(path: &Path, out: &mut Vec<BagMessage>) -> Result<()> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| Error::invalid(path, format!("not a readable MCAP file: {e}")))?;
    for m in stream {
        let m = m.map_err(|e| Error::invalid(path, format!("MCAP: {e}")))?;
        let type_name = m
            .channel
            .schema
            .as_ref()
            .map_or_else(String::new, |s| s.name.clone());
        if m.channel.message_encoding != "cdr" {
            return Err(Error::invalid(
                path,
                format!(
                    "topic {}: message encoding {:?}, not cdr (ROS 2's)",
                    m.channel.topic, m.channel.message_encoding
                ),
            ));
        }
        out.push(BagMessage {
            topic: m.channel.topic.clone(),
            type_name,
            log_time_ns: m.log_time as i64,
            data: m.data.into_owned(),
        });
    }
    Ok(())
}

fn read_sqlite(path: &Path, out: &mut Vec<BagMessage>) -> Result<()> {
    let sql = |e: rusqlite::Error| {
        Error::invalid(path, format!("not a readable rosbag2 SQLite file: {e}"))
    };
    let db =
        rusqlite::Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .map_err(sql)?;
    let mut topics = std::collections::HashMap::new();
    {
        let mut q = db
            .prepare("SELECT id, name, type, serialization_format FROM topics")
            .map_err(sql)?;
        let rows = q
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(sql)?;
        for row in rows {
            let (id, name, ty, ser) = row.map_err(sql)?;
            if ser != "cdr" {
                return Err(Error::invalid(
                    path,
                    format!("topic {name}: serialization {ser:?}, not cdr (ROS 2's)"),
                ));
            }
            topics.insert(id, (name, ty));
        }
    }
    let mut q = db
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(sql)?;
    let rows = q
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, i64>(1)?,
                r.get::<_, Vec<u8>>(2)?,
            ))
        })
        .map_err(sql)?;
    for row in rows {
        let (tid, t, data) = row.map_err(sql)?;
        let (topic, type_name) = topics.get(&tid).cloned().ok_or_else(|| {
            Error::invalid(
                path,
                format!("a message names topic id {tid}, which the topics table lacks"),
            )
        })?;
        out.push(BagMessage {
            topic,
            type_name,
            log_time_ns: t,
            data,
        });
    }
    Ok(())
}

/// The message definitions written as MCAP schemas (`ros2msg`).
fn schema_text(type_name: &str) -> &'static str {
    match type_name {
        "sensor_msgs/msg/Range" => "std_msgs/Header header\nuint8 radiation_type\nfloat32 field_of_view\nfloat32 min_range\nfloat32 max_range\nfloat32 range\n",
        "nav_msgs/msg/Odometry" => "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        "tf2_msgs/msg/TFMessage" => "geometry_msgs/TransformStamped[] transforms\n",
        _ => "",
    }
}

/// Writes `messages` as a rosbag2 bag folder at `dir` (created; it must not exist):
/// `metadata.yaml` and `bag_0.mcap` or `bag_0.db3`.
pub fn write_bag(dir: &Path, format: BagFormat, messages: &[BagMessage]) -> Result<()> {
    if dir.exists() {
        return Err(Error::invalid(
            dir,
            "exists already: a bag is written to a new folder",
        ));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut topics: Vec<(String, String)> = Vec::new();
    for m in messages {
        if !topics.iter().any(|(t, _)| *t == m.topic) {
            topics.push((m.topic.clone(), m.type_name.clone()));
        }
    }
    let (file, storage) = match format {
        BagFormat::Mcap => ("bag_0.mcap", "mcap"),
        BagFormat::Sqlite => ("bag_0.db3", "sqlite3"),
    };
    let path = dir.join(file);
    match format {
        BagFormat::Mcap => write_mcap(&path, &topics, messages)?,
        BagFormat::Sqlite => write_sqlite(&path, &topics, messages)?,
    }
    let (t0, t1) = messages.iter().fold((i64::MAX, i64::MIN), |(a, b), m| {
        (a.min(m.log_time_ns), b.max(m.log_time_ns))
    });
    let mut yaml = format!(
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: {storage}\n  relative_file_paths:\n    - {file}\n  duration:\n    nanoseconds: {}\n  starting_time:\n    nanoseconds_since_epoch: {}\n  message_count: {}\n  topics_with_message_count:\n",
        if messages.is_empty() { 0 } else { t1 - t0 },
        if messages.is_empty() { 0 } else { t0 },
        messages.len()
    );
    for (t, ty) in &topics {
        let n = messages.iter().filter(|m| m.topic == *t).count();
        yaml.push_str(&format!(
            "    - topic_metadata:\n        name: {t}\n        type: {ty}\n        serialization_format: cdr\n      message_count: {n}\n"
        ));
    }
    std::fs::write(dir.join("metadata.yaml"), yaml).map_err(|e| Error::io(dir, e))
}

fn write_mcap(path: &Path, topics: &[(String, String)], messages: &[BagMessage]) -> Result<()> {
    let err = |e: mcap::McapError| Error::invalid(path, format!("writing MCAP: {e}"));
    let f = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(f))
        .map_err(err)?;
    let mut ids = std::collections::HashMap::new();
    for (t, ty) in topics {
        let schema = w
            .add_schema(ty, "ros2msg", schema_text(ty).as_bytes())
            .map_err(err)?;
        let ch = w
            .add_channel(schema, t, "cdr", &Default::default())
            .map_err(err)?;
        ids.insert(t.clone(), ch);
    }
    for (seq, m) in messages.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: ids[&m.topic],
            sequence: seq as u32,
            log_time: m.log_time_ns as u64,
            publish_time: m.log_time_ns as u64,
        };
        w.write_to_known_channel(&header, &m.data).map_err(err)?;
    }
    w.finish().map_err(err)?;
    Ok(())
}

fn write_sqlite(path: &Path, topics: &[(String, String)], messages: &[BagMessage]) -> Result<()> {
    let sql = |e: rusqlite::Error| Error::invalid(path, format!("writing SQLite: {e}"));
    let mut db = rusqlite::Connection::open(path).map_err(sql)?;
    db.execute_batch(
        "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
         INSERT INTO schema VALUES (3, 'humble');
         CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                             serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                               timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
    )
    .map_err(sql)?;
    let tx = db.transaction().map_err(sql)?;
    for (i, (t, ty)) in topics.iter().enumerate() {
        tx.execute(
            "INSERT INTO topics VALUES (?1, ?2, ?3, 'cdr', '')",
            rusqlite::params![i as i64 + 1, t, ty],
        )
        .map_err(sql)?;
    }
    {
        let mut q = tx
            .prepare("INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)")
            .map_err(sql)?;
        for m in messages {
            let tid = topics
                .iter()
                .position(|(t, _)| *t == m.topic)
                .expect("listed") as i64
                + 1;
            q.execute(rusqlite::params![tid, m.log_time_ns, m.data])
                .map_err(sql)?;
        }
    }
    tx.commit().map_err(sql)
}
