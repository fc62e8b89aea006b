//! sim-proc as an executable of its own (the same as `streamrl sim-proc`): see `streamrl::process`.

fn main() -> std::process::ExitCode {
    streamrl::process::main(streamrl::process::Process::Sim)
}
