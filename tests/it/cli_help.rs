//! Every command's `--help` and the README agree: the README's "Options by command"
//! lists exactly the options each command's help shows, and every command is listed.
//! The help also documents the environment variables.

use crate::common;

use std::collections::BTreeSet;

use common::gridfuse;

/// The commands `gridfuse --help` lists (without `help`).
fn commands() -> Vec<String> {
    let (code, out, err) = gridfuse(&["--help"]);
    assert_eq!(code, 0, "{err}");
    out.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| *n != "help")
        .map(String::from)
        .collect()
}

/// The long options a command's help shows (without --help and --version).
fn help_flags(command: &str) -> BTreeSet<String> {
    let (code, out, err) = gridfuse(&[command, "--help"]);
    assert_eq!(code, 0, "{command}: {err}");
    out.lines()
        .filter_map(|l| {
            let t = l.trim_start();
            let t = match t.strip_prefix('-') {
                Some(rest) if !rest.starts_with('-') => rest.get(3..)?, // "-v, --verbose"
                _ => t,
            };
            let flag: String = t
                .strip_prefix("--")?
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                .collect();
            (!flag.is_empty() && l.starts_with(' ')).then(|| format!("--{flag}"))
        })
        .filter(|f| f != "--help" && f != "--version")
        .collect()
}

/// The README's list: `- \`gridfuse NAME\`: \`--a\` \`--b\` …` lines, by command.
fn readme_flags() -> Vec<(String, BTreeSet<String>)> {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let section = readme
        .split("### Options by command")
        .nth(1)
        .expect("README has an \"Options by command\" section");
    section
        .lines()
        .filter_map(|l| l.strip_prefix("- `gridfuse "))
        .map(|l| {
            let (name, rest) = l.split_once("`:").expect("- `gridfuse NAME`: flags");
            let flags = rest
                .split('`')
                .filter(|t| t.starts_with("--"))
                .map(String::from)
                .collect();
            (name.to_string(), flags)
        })
        .collect()
}

#[test]
fn the_readme_lists_every_command_with_the_options_its_help_shows() {
    let listed = readme_flags();
    let names: Vec<&String> = listed.iter().map(|(n, _)| n).collect();
    let commands = commands();
    assert_eq!(
        names.iter().map(|s| s.as_str()).collect::<BTreeSet<_>>(),
        commands.iter().map(|s| s.as_str()).collect::<BTreeSet<_>>(),
        "commands in the README vs gridfuse --help"
    );
    for (name, flags) in &listed {
        let help = help_flags(name);
        // A command with no options (batch-merge) is listed as "(none)"; a parse that
        // found nothing where the README lists options fails below as "stale".
        assert!(
            !help.is_empty() || flags.is_empty(),
            "{name}: parsed no options from its help"
        );
        let missing: Vec<_> = help.difference(flags).collect();
        let stale: Vec<_> = flags.difference(&help).collect();
        assert!(
            missing.is_empty() && stale.is_empty(),
            "gridfuse {name}: in --help but not the README: {missing:?}; in the README but not --help: {stale:?}"
        );
    }
}

#[test]
fn help_documents_the_environment_and_usage_errors_look_like_other_errors() {
    for args in [
        &["--help"][..],
        &["map", "--help"],
        &["fuse", "--help"],
        &["bench", "--help"],
    ] {
        let (code, out, _) = gridfuse(args);
        assert_eq!(code, 0);
        for var in [
            "WGPU_BACKEND",
            "WGPU_ADAPTER_NAME",
            "WGPU_POWER_PREF",
            "NODEVICE_SELECT",
        ] {
            assert!(out.contains(var), "{args:?} --help does not name {var}");
        }
    }
    let (code, _, err) = gridfuse(&["map", "--no-such-flag"]);
    assert_eq!(code, 2);
    assert!(err.starts_with("gridfuse: error: "), "{err}");
    // Negative numbers are values, not flags.
    let (code, _, err) = gridfuse(&["local-maps", "--heading-deg", "-90", "--help"]);
    assert_eq!(code, 0, "{err}");
}

/// Mesa's device-select layer stays quiet without the user's help: no
/// "XDG_RUNTIME_DIR is invalid" when that variable and NODEVICE_SELECT are unset.
#[test]
fn no_device_select_noise_without_xdg_runtime_dir() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("l.jsonl");
    std::fs::write(
        &log,
        "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":0,\"odom_pose\":[0,0,0],\"sensors\":[0,0,300,300,0,0,0,0]}\n",
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gridfuse"))
        .args(["fuse", "--backend", "auto", "--log"])
        .arg(&log)
        .arg("--out")
        .arg(dir.path().join("o"))
        .env_remove("NODEVICE_SELECT")
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
}
