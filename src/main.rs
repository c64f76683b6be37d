//! `rollmap` command line: parse, call the library, print.

mod cli;

fn main() {
    if let Err(e) = cli::main() {
        // A closed pipe (`rollmap tire --csv | head`) is not an error of ours.
        if e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)) {
            return;
        }
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}
