//! `fgrcl-compass`: the `fgrcl` command line with the compass plugin linked in.

fn main() -> std::process::ExitCode {
    plugin_compass::link();
    fgrcl_app::main()
}
