//! Finds the system hypre, checks that its configuration matches what the bindings in `src/lib.rs`
//! assume, and tells cargo how to link it.
//!
//! Search order (the first that applies wins):
//! 1. `HYPRE_DIR`: an install prefix with `include/` (or `include/hypre/`) and `lib/` (or `lib64/`);
//! 2. `HYPRE_INCLUDE_DIR` and `HYPRE_LIB_DIR`, given together;
//! 3. pkg-config, package `HYPRE` (or `hypre`), when a `.pc` file is installed;
//! 4. the Debian/Ubuntu locations of `libhypre-dev`: `/usr/include/hypre`, `/usr/lib/<multiarch>`.
//!
//! `HYPRE_LIB_NAME` overrides the library name (default `HYPRE`, i.e. `libHYPRE.so`).
//! The header `HYPRE.h` must exist in the include directory, and `HYPRE_config.h` decides the integer
//! width (the `hypre_bigint` / `hypre_mixedint` cfgs); single, long-double or complex builds, builds
//! without MPI and GPU builds are refused with a message that says why.

use std::env;
use std::path::{Path, PathBuf};

const ENV_VARS: [&str; 4] = ["HYPRE_DIR", "HYPRE_INCLUDE_DIR", "HYPRE_LIB_DIR", "HYPRE_LIB_NAME"];

/// Oldest release accepted (`HYPRE_RELEASE_NUMBER`, 2.20.0). The bindings follow the 2.26 headers
/// and are tested with 2.26 only; old releases lack `HYPRE_Init`.
const MIN_RELEASE: u64 = 22000;

struct Found {
    include: PathBuf,
    lib_dirs: Vec<PathBuf>,
    how: String,
}

fn main() {
    for v in ENV_VARS {
        println!("cargo:rerun-if-env-changed={v}");
    }
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rustc-check-cfg=cfg(hypre_bigint)");
    println!("cargo:rustc-check-cfg=cfg(hypre_mixedint)");

    let found = match locate() {
        Ok(f) => f,
        Err(why) => fail(&format!(
            "hypre was not found: {why}\n\
             Install it (Debian/Ubuntu: `apt-get install libhypre-dev`) or point the build at an \
             existing installation with one of\n  \
             HYPRE_DIR=/path/to/prefix            (with include/ and lib/ below it)\n  \
             HYPRE_INCLUDE_DIR=... HYPRE_LIB_DIR=...\n  \
             PKG_CONFIG_PATH=...                   (a directory holding HYPRE.pc)\n\
             See hypre-sys/README.md."
        )),
    };

    let header = found.include.join("HYPRE.h");
    if !header.is_file() {
        fail(&format!("{} does not exist (hypre located via {}); set HYPRE_DIR or HYPRE_INCLUDE_DIR", header.display(), found.how));
    }
    let config_path = found.include.join("HYPRE_config.h");
    let config = std::fs::read_to_string(&config_path).unwrap_or_else(|e| {
        fail(&format!("cannot read {} (hypre located via {}): {e}", config_path.display(), found.how))
    });
    println!("cargo:rerun-if-changed={}", config_path.display());
    let cfg = Config::parse(&config);
    check(&cfg, &config_path);

    if cfg.defined("HYPRE_BIGINT") {
        println!("cargo:rustc-cfg=hypre_bigint");
    } else if cfg.defined("HYPRE_MIXEDINT") {
        println!("cargo:rustc-cfg=hypre_mixedint");
    }

    for d in &found.lib_dirs {
        println!("cargo:rustc-link-search=native={}", d.display());
    }
    let name = env::var("HYPRE_LIB_NAME").unwrap_or_else(|_| "HYPRE".into());
    println!("cargo:rustc-link-lib={name}");

    let version = cfg.value("HYPRE_RELEASE_VERSION").map(|v| v.trim_matches('"').to_string()).unwrap_or_default();
    println!("cargo:rustc-env=HYPRE_SYS_RELEASE_VERSION={version}");
    println!("cargo:rustc-env=HYPRE_SYS_INCLUDE_DIR={}", found.include.display());
    // Metadata for dependents' build scripts (DEP_HYPRE_INCLUDE, DEP_HYPRE_VERSION).
    println!("cargo:include={}", found.include.display());
    println!("cargo:version={version}");
}

fn fail(msg: &str) -> ! {
    panic!("\nhypre-sys: {msg}\n");
}

fn locate() -> Result<Found, String> {
    if let Some(prefix) = env::var_os("HYPRE_DIR") {
        let prefix = PathBuf::from(prefix);
        let include = [prefix.join("include"), prefix.join("include").join("hypre")]
            .into_iter()
            .find(|d| d.join("HYPRE.h").is_file())
            .ok_or_else(|| format!("HYPRE_DIR={} has no include/HYPRE.h (nor include/hypre/HYPRE.h)", prefix.display()))?;
        let lib_dirs: Vec<PathBuf> = [prefix.join("lib"), prefix.join("lib64")].into_iter().filter(|d| d.is_dir()).collect();
        if lib_dirs.is_empty() {
            return Err(format!("HYPRE_DIR={} has neither lib/ nor lib64/", prefix.display()));
        }
        return Ok(Found { include, lib_dirs, how: format!("HYPRE_DIR={}", prefix.display()) });
    }
    match (env::var_os("HYPRE_INCLUDE_DIR"), env::var_os("HYPRE_LIB_DIR")) {
        (Some(i), Some(l)) => {
            let (include, lib) = (PathBuf::from(i), PathBuf::from(l));
            if !lib.is_dir() {
                return Err(format!("HYPRE_LIB_DIR={} is not a directory", lib.display()));
            }
            return Ok(Found { include, lib_dirs: vec![lib], how: "HYPRE_INCLUDE_DIR/HYPRE_LIB_DIR".into() });
        }
        (Some(_), None) | (None, Some(_)) => {
            return Err("HYPRE_INCLUDE_DIR and HYPRE_LIB_DIR must be set together".into());
        }
        (None, None) => {}
    }
    for pkg in ["HYPRE", "hypre"] {
        // Only the paths are taken from pkg-config; the link line is written below.
        if let Ok(lib) = pkg_config::Config::new().cargo_metadata(false).probe(pkg) {
            let include = lib
                .include_paths
                .iter()
                .flat_map(|p| [p.clone(), p.join("hypre")])
                .find(|d| d.join("HYPRE.h").is_file());
            if let Some(include) = include {
                return Ok(Found { include, lib_dirs: lib.link_paths.clone(), how: format!("pkg-config {pkg}") });
            }
        }
    }
    let multiarch = multiarch_dir();
    let include = PathBuf::from("/usr/include/hypre");
    let mut lib_dirs = Vec::new();
    for d in [multiarch.as_deref().map(|m| Path::new("/usr/lib").join(m)), Some(PathBuf::from("/usr/lib64")), Some(PathBuf::from("/usr/lib"))]
        .into_iter()
        .flatten()
    {
        if d.join("libHYPRE.so").exists() || d.join("libHYPRE.a").exists() {
            lib_dirs.push(d);
            break;
        }
    }
    if include.join("HYPRE.h").is_file() && !lib_dirs.is_empty() {
        return Ok(Found { include, lib_dirs, how: "the Debian default paths".into() });
    }
    Err(format!(
        "none of HYPRE_DIR, HYPRE_INCLUDE_DIR/HYPRE_LIB_DIR is set, pkg-config knows no HYPRE package, \
         and the default paths (/usr/include/hypre/HYPRE.h, libHYPRE.so in /usr/lib{}) do not hold it",
        multiarch.map(|m| format!("/{m}")).unwrap_or_default()
    ))
}

/// Debian multiarch triple, e.g. `x86_64-linux-gnu`, from the target cargo builds for.
fn multiarch_dir() -> Option<String> {
    let arch = env::var("CARGO_CFG_TARGET_ARCH").ok()?;
    let os = env::var("CARGO_CFG_TARGET_OS").ok()?;
    let envv = env::var("CARGO_CFG_TARGET_ENV").unwrap_or_default();
    if os != "linux" {
        return None;
    }
    let arch = match arch.as_str() {
        "x86" => "i386",
        a => a,
    };
    Some(format!("{arch}-linux-{}", if envv.is_empty() { "gnu" } else { &envv }))
}

/// The `#define`s of `HYPRE_config.h`.
struct Config {
    defines: Vec<(String, String)>,
}

impl Config {
    fn parse(text: &str) -> Self {
        let defines = text
            .lines()
            .filter_map(|l| {
                let rest = l.trim_start().strip_prefix("#define")?;
                let mut it = rest.trim().splitn(2, char::is_whitespace);
                let name = it.next()?.to_string();
                Some((name, it.next().unwrap_or("").trim().to_string()))
            })
            .collect();
        Self { defines }
    }
    fn defined(&self, name: &str) -> bool {
        self.defines.iter().any(|(n, v)| n == name && v != "0")
    }
    fn value(&self, name: &str) -> Option<&str> {
        self.defines.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_str())
    }
}

/// Refuses hypre builds whose types or memory model differ from what the bindings assume.
fn check(cfg: &Config, path: &Path) {
    let refuse = |macro_: &str, why: &str| {
        if cfg.defined(macro_) {
            fail(&format!(
                "{} defines {macro_}: {why}. The bindings support double-precision real hypre built with MPI \
                 and host memory (HYPRE_Int 32 or 64 bit). Point HYPRE_DIR at such a build.",
                path.display()
            ));
        }
    };
    refuse("HYPRE_SINGLE", "HYPRE_Real is float, the bindings pass f64");
    refuse("HYPRE_LONG_DOUBLE", "HYPRE_Real is long double, the bindings pass f64");
    refuse("HYPRE_COMPLEX", "HYPRE_Complex is double _Complex, the bindings pass real f64 values");
    refuse("HYPRE_SEQUENTIAL", "hypre was built without MPI (MPI_Comm is an int there)");
    for gpu in ["HYPRE_USING_GPU", "HYPRE_USING_CUDA", "HYPRE_USING_HIP", "HYPRE_USING_SYCL", "HYPRE_USING_DEVICE_OPENMP"] {
        refuse(gpu, "device builds need hypre's memory-location API, which the bindings do not cover");
    }
    if !cfg.defined("HYPRE_HAVE_MPI") {
        println!("cargo:warning=hypre-sys: {} does not define HYPRE_HAVE_MPI; assuming an MPI build", path.display());
    }
    match cfg.value("HYPRE_RELEASE_NUMBER").and_then(|v| v.parse::<u64>().ok()) {
        Some(n) if n < MIN_RELEASE => fail(&format!(
            "{} reports hypre release number {n}; the bindings need 2.20.0 or newer (written and tested against 2.26.0)",
            path.display()
        )),
        Some(_) => {}
        None => println!("cargo:warning=hypre-sys: no HYPRE_RELEASE_NUMBER in {}; assuming a 2.2x release", path.display()),
    }
}
