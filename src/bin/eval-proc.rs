//! eval-proc as an executable of its own (the same as `streamrl eval-proc`): see `streamrl::process`.

fn main() -> std::process::ExitCode {
    streamrl::process::main(streamrl::process::Process::Eval)
}
