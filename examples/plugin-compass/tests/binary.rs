//! The plugin binary (`fn main() { fgrcl_app::main_with(&[&plugin_compass::PLUGINS]) }`, no
//! returned value) knows the plugin's kinds and exits with the command's code.

use std::process::Command;

fn compass(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_fgrcl-compass"))
        .args(args)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn the_plugin_binary_lists_checks_and_exits_with_the_commands_code() {
    let (code, text) = compass(&["plugins"]);
    assert_eq!(code, 0, "{text}");
    assert!(
        text.contains("compass_pose3") && text.contains("height_pose3"),
        "{text}"
    );
    let (code, text) = compass(&["check-jacobians", "--kind", "height_pose3", "--cases", "50"]);
    assert_eq!(code, 0, "{text}");
    let (code, text) = compass(&["check-jacobians", "--kind", "no_such_kind"]);
    assert_eq!(code, 2, "{text}");
}
