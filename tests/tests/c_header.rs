//! `include/nullstiff/payloads.h` against the Rust layout: a C program compiled against the header
//! prints what the C compiler makes of it, which must equal the Rust side's numbers.

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, ensure};
use nullstiff_schemas::layout::layouts;

#[test]
fn the_c_header_has_the_rust_sizes_alignments_and_offsets() -> Result<()> {
    let include = Path::new(env!("CARGO_MANIFEST_DIR")).join("../include");
    let all = layouts();
    let (mut program, mut expected) = (String::new(), String::new());
    program.push_str("#include <stdio.h>\n#include <nullstiff/payloads.h>\nint main(void) {\n");
    for p in &all.payloads {
        let c = format!("nullstiff_{}", p.name);
        let _ = writeln!(
            program,
            "    printf(\"%s %zu %zu %s %d\\n\", \"{c}\", sizeof({c}), _Alignof({c}), NULLSTIFF_{}_TYPE_NAME, NULLSTIFF_{}_LAYOUT_VERSION);",
            p.name.to_uppercase(),
            p.name.to_uppercase()
        );
        let _ = writeln!(
            expected,
            "{c} {} {} {} {}",
            p.size_bytes, p.align_bytes, p.type_name, p.layout_version
        );
        for f in &p.fields {
            let _ = writeln!(
                program,
                "    printf(\"%s.%s %zu %zu\\n\", \"{c}\", \"{0}\", offsetof({c}, {0}), sizeof((({c} *)0)->{0}));",
                f.name
            );
            let _ = writeln!(expected, "{c}.{} {} {}", f.name, f.offset_bytes, f.size_bytes);
        }
    }
    program.push_str("    return 0;\n}\n");

    let dir = tempfile::tempdir()?;
    let source = dir.path().join("layout.c");
    let exe = dir.path().join("layout");
    std::fs::write(&source, &program)?;
    let cc = std::env::var_os("CC").unwrap_or_else(|| "cc".into());
    let build = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I"])
        .arg(&include)
        .arg(&source)
        .arg("-o")
        .arg(&exe)
        .output()
        .context("run the C compiler (cc, or $CC)")?;
    ensure!(
        build.status.success(),
        "the C program does not compile against payloads.h:\n{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let out = Command::new(&exe).output()?;
    ensure!(out.status.success());
    let printed = String::from_utf8(out.stdout)?;
    ensure!(printed == expected, "C says:\n{printed}\nRust says:\n{expected}");
    Ok(())
}

#[test]
fn the_c_header_compiles_as_cpp_and_its_asserts_can_fail() -> Result<()> {
    let include = Path::new(env!("CARGO_MANIFEST_DIR")).join("../include");
    let dir = tempfile::tempdir()?;
    let cpp = dir.path().join("header.cpp");
    std::fs::write(
        &cpp,
        "#include <nullstiff/payloads.h>\nint main() { return 0; }\n",
    )?;
    let cxx = std::env::var_os("CXX").unwrap_or_else(|| "c++".into());
    let build = Command::new(&cxx)
        .args(["-std=c++17", "-Wall", "-Werror", "-fsyntax-only", "-I"])
        .arg(&include)
        .arg(&cpp)
        .output()
        .context("run the C++ compiler (c++, or $CXX)")?;
    ensure!(
        build.status.success(),
        "{}",
        String::from_utf8_lossy(&build.stderr)
    );

    // A header whose struct lost a field must not compile: the asserts are live.
    let header = std::fs::read_to_string(include.join("nullstiff/payloads.h"))?;
    let broken = header.replacen("    uint32_t reserved;", "", 1);
    ensure!(
        broken != header,
        "the header has no `uint32_t reserved;` to remove"
    );
    std::fs::create_dir_all(dir.path().join("nullstiff"))?;
    std::fs::write(dir.path().join("nullstiff/payloads.h"), broken)?;
    let build = Command::new(&cxx)
        .args(["-std=c++17", "-fsyntax-only", "-I"])
        .arg(dir.path())
        .arg(&cpp)
        .output()?;
    ensure!(!build.status.success(), "a header with a field missing compiled");
    ensure!(
        String::from_utf8_lossy(&build.stderr).contains("static assertion failed"),
        "{}",
        String::from_utf8_lossy(&build.stderr)
    );
    Ok(())
}
