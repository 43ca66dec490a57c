fn main() {
    fgrcl_app::main()
}
