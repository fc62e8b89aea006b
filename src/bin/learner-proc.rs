//! learner-proc as an executable of its own (the same as `streamrl learner-proc`): see `streamrl::process`.

fn main() -> std::process::ExitCode {
    streamrl::process::main(streamrl::process::Process::Learner)
}
