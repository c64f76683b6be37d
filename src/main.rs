//! `rollmap` command line: parse, call the library, print.

mod cli;

fn main() {
    quiet_headless_vulkan();
    if let Err(e) = cli::main() {
        // A closed pipe (`rollmap tire --csv | head`) is not an error of ours.
        if e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)) {
            return;
        }
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

/// Mesa's Vulkan loader prints "XDG_RUNTIME_DIR is invalid" on headless
/// machines where the variable is unset; give it a private directory then.
/// Runs first, before any thread exists.
fn quiet_headless_vulkan() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join("rollmap-xdg-runtime");
        if std::fs::create_dir_all(&dir).is_ok() {
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            }
            // SAFETY: single-threaded at this point (first statement of main).
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
        }
    }
}
