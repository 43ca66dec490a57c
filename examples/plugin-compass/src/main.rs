//! `fgrcl-compass`: the `fgrcl` command line with the example plugins linked in.

fn main() {
    fgrcl_app::main_with(&[&plugin_compass::PLUGINS])
}
