//! The WGSL sources and their composition. WGSL has no module system, so each
//! file states what it is and what it uses in naga_oil's syntax:
//! `#define_import_path rollmap::NAME` and `#import rollmap::OTHER` lines.
//! A kernel is a root file (entry point `main`); its source is the generated
//! constants prelude followed by every module it imports, depth first, each
//! once, dependencies before their users, then the root. Directive lines stay
//! in as comments, so a line of the composed source maps back to a file and
//! line of `shaders/` for parse and validation errors alike.

pub use super::kernels::{Kernel, KernelSpec, FILES, KERNELS};
use super::layout::wgsl_constants;

/// Where a file's lines start in a composed source: (file, first line), in order.
pub type SourceMap = Vec<(String, usize)>;

fn import_path(text: &str) -> Option<&str> {
    text.lines().find_map(|l| l.trim().strip_prefix("#define_import_path ").map(str::trim))
}

fn imports(text: &str) -> impl Iterator<Item = &str> {
    text.lines().filter_map(|l| l.trim().strip_prefix("#import ").map(str::trim))
}

/// Composes the source of a root file from `files`; fails on an unknown
/// import or an import cycle, naming the file.
pub fn compose(root: &str, files: &[(&str, &str)]) -> Result<(String, SourceMap), String> {
    let text_of = |name: &str| files.iter().find(|(n, _)| *n == name).map(|(_, t)| *t);
    let file_of = |path: &str| files.iter().find(|(_, t)| import_path(t) == Some(path)).map(|(n, _)| *n);
    fn visit<'a>(
        file: &'a str,
        text_of: &dyn Fn(&str) -> Option<&'a str>,
        file_of: &dyn Fn(&str) -> Option<&'a str>,
        stack: &mut Vec<&'a str>,
        order: &mut Vec<&'a str>,
    ) -> Result<(), String> {
        if order.contains(&file) {
            return Ok(());
        }
        if stack.contains(&file) {
            return Err(format!("shaders/{file}: import cycle through {}", stack.join(" -> ")));
        }
        let text = text_of(file).ok_or_else(|| format!("shaders/{file}: no such shader file"))?;
        stack.push(file);
        for imp in imports(text) {
            let dep = file_of(imp).ok_or_else(|| format!("shaders/{file}: `#import {imp}`: no file defines that import path"))?;
            visit(dep, text_of, file_of, stack, order)?;
        }
        stack.pop();
        order.push(file);
        Ok(())
    }
    let mut order = vec![];
    visit(root, &text_of, &file_of, &mut vec![], &mut order)?;
    let mut src = wgsl_constants();
    let mut map = vec![];
    for file in order {
        map.push((file.to_string(), src.lines().count() + 1));
        for line in text_of(file).unwrap_or_default().lines() {
            let t = line.trim_start();
            if t.starts_with("#import ") || t.starts_with("#define_import_path ") {
                src.push_str("// ");
            }
            src.push_str(line);
            src.push('\n');
        }
    }
    Ok((src, map))
}

/// The composed source of a kernel and its source map.
pub fn kernel_source(kernel: impl Into<Kernel>) -> (String, SourceMap) {
    compose(kernel.into().root(), FILES).expect("the shipped shaders compose (tests/gpu_layout.rs)")
}

/// Which file and line of `shaders/` a line of the composed source is.
pub fn locate(map: &SourceMap, line: usize) -> String {
    match map.iter().rev().find(|(_, start)| *start <= line) {
        Some((name, start)) => format!("shaders/{name}:{}", line - start + 1),
        None => format!("constants prelude line {line}"),
    }
}

/// Parses and validates a kernel with naga; returns the module and its workgroup size.
pub fn validate(kernel: impl Into<Kernel>) -> Result<(naga::Module, [u32; 3]), String> {
    let k: Kernel = kernel.into();
    validate_files(k.name(), k.root(), FILES)
}

/// Parses and validates the kernel of root file `root` composed from `files`;
/// errors name the kernel and the file and line they come from.
pub fn validate_files(name: &str, root: &str, files: &[(&str, &str)]) -> Result<(naga::Module, [u32; 3]), String> {
    let (src, map) = compose(root, files).map_err(|e| format!("{name} kernel: {e}"))?;
    let module = naga::front::wgsl::parse_str(&src).map_err(|e| {
        let loc = e.location(&src).map(|l| locate(&map, l.line_number as usize)).unwrap_or_default();
        format!("{name} kernel: WGSL parse error at {loc}: {}", e.emit_to_string(&src))
    })?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all()).validate(&module).map_err(|e| {
        let loc = e.spans().next().map(|(span, _)| locate(&map, span.location(&src).line_number as usize)).unwrap_or_default();
        format!("{name} kernel: WGSL validation error at {loc}: {}", e.emit_to_string(&src))
    })?;
    let ep = module.entry_points.iter().find(|e| e.name == "main").ok_or_else(|| format!("{name} kernel has no `main`"))?;
    let wg = ep.workgroup_size;
    Ok((module, wg))
}
