fn main() -> std::process::ExitCode {
    fgrcl_app::main()
}
