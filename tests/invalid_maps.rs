//! One invalid map file per failure mode; each must be refused with the file, the line and
//! column where known, and what is wrong, and exit 1 (never a panic), in under a second.

use std::process::Command;

fn refuse(file: &str) -> String {
    let path = format!("tests/invalid_maps/{file}");
    let started = std::time::Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args(["eval", "--no-ui", "--episodes", "1", "--map", &path])
        .output()
        .unwrap();
    assert!(
        started.elapsed() < std::time::Duration::from_secs(1),
        "{file}: took {:?}",
        started.elapsed()
    );
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(1), "{file}: {stderr}");
    assert!(!stderr.contains("panicked"), "{file}: {stderr}");
    assert!(
        stderr.contains(&path),
        "{file}: message lacks the path: {stderr}"
    );
    stderr
}

macro_rules! invalid {
    ($($test:ident: $file:literal => $($want:literal),+;)*) => {$(
        #[test]
        fn $test() {
            let msg = refuse($file);
            $(assert!(msg.contains($want), "{}: wanted {:?} in {msg}", $file, $want);)+
        }
    )*};
}

invalid! {
    syntax_error: "syntax_error.toml" => ":2:12:", "unclosed array table";
    unknown_key: "unknown_key.toml" => ":9:1:", "unknown field `colour`";
    missing_field: "missing_field.toml" => ":3:1:", "obstacle 1 (rect): missing field `h`";
    missing_coordinate: "missing_coordinate.toml" => ":3:1:", "missing field `x`";
    missing_name: "missing_name.toml" => ":1:1:", "missing field `name`";
    nan: "nan.toml" => ":3:1:", "x must be finite, got NaN";
    inf: "inf.toml" => ":3:1:", "w must be finite, got inf";
    negative_size: "negative_size.toml" => ":3:1:", "w must be positive, got -50";
    zero_radius: "zero_radius.toml" => ":3:1:", "r must be positive, got 0";
    zero_map_size: "zero_map_size.toml" => ":2:8:", "size must be two finite positive numbers";
    outside: "outside.toml" => ":10:1:", "obstacle 2 (rect) lies entirely outside the 800x800 map";
    unknown_shape: "unknown_shape.toml" => ":3:1:", "unknown shape `triangle`";
    wrong_type: "wrong_type.toml" => ":5:5:", "invalid type: string \"left\", expected f64";
    field_for_other_shape: "field_for_other_shape.toml" => ":3:1:", "field `r` does not apply";
    random_negative: "random_negative.toml" => ":3:1:", "random: size must be finite and positive";
    no_free_space: "no_free_space.toml" => "no free space for the agent";
    random_too_many: "random_too_many.toml" => ":2:1:", "random: 1001 squares of 5", "at most 1000 squares";
    random_covers_the_map: "random_covers_the_map.toml" => ":2:1:", "cover 70 % of the map";
    bidi_override_name: "bidi_override_name.toml" => ":1:8:", "name contains the control character '\\u{202e}'";
    name_too_long: "name_too_long.toml" => ":1:8:", "name is 65 characters, at most 64";
    size_three_numbers: "size_three_numbers.toml" => ":2:8:", "size must be [width, height], got 3 numbers";
    size_over_limit: "size_over_limit.toml" => ":2:8:", "over the 100000-unit limit of a side";
    control_character_name: "control_character_name.toml" => ":1:8:", "name contains the control character '\\u{1b}'";
}

#[test]
fn every_invalid_file_has_a_test() {
    let src = include_str!("invalid_maps.rs");
    for entry in std::fs::read_dir("tests/invalid_maps").unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        assert!(src.contains(&format!("\"{name}\"")), "{name} has no test");
    }
}

#[test]
fn unknown_map_name_is_a_clear_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args(["eval", "--no-ui", "--map", "env9"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let e = String::from_utf8(out.stderr).unwrap();
    assert!(e.contains("env9") && e.contains("bundled: env1"), "{e}");
}
