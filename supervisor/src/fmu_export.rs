//! `sbw fmu export`: the plant as an FMI 2.0 co-simulation FMU (docs/fmu.md).
//!
//! The FMU is a zip of `modelDescription.xml` (made from the variable table of the
//! `sbw-plant-fmu` crate, the one the shared library itself uses), the shared library that
//! cargo builds beside `sbw` (`binaries/linux64/sbw_plant.so`), and the parameter set with the
//! vehicle's defaults as resources (`resources/params.toml`, `resources/vehicle.toml`), which the
//! library reads when instantiated.

use sbw_plant_fmu::{
    xml, ParamSpace, VehicleDefaults, LIBRARY_FILE, MODEL_IDENTIFIER, PARAMS_RESOURCE,
    VEHICLE_RESOURCE,
};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// What to export.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Parameter set: "unladen", "laden" or a parameter TOML file.
    pub params: String,
    /// Default of the FMU parameter `speed_kmh` \[km/h\].
    pub speed_kmh: f64,
    /// Default of the FMU parameter `mu` [-].
    pub mu: f64,
    /// The .fmu file to write.
    pub out: PathBuf,
}

/// The FMI 2.0 platform folder of this build (the only one the FMU has).
fn platform() -> Result<&'static str, String> {
    match (std::env::consts::OS, std::env::consts::ARCH) {
        ("linux", "x86_64") => Ok("linux64"),
        (os, arch) => Err(format!(
            "FMI 2.0 names no binaries folder for {os} on {arch}; the FMU export supports 64-bit x86 Linux (binaries/linux64)"
        )),
    }
}

/// The directory of the running executable, where cargo puts the FMU's shared library too.
pub fn library_dir() -> Result<PathBuf, String> {
    let exe = std::env::current_exe()
        .map_err(|e| format!("cannot find the sbw executable's own path: {e}"))?;
    exe.parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| format!("the sbw executable {} has no directory", exe.display()))
}

/// The shared library in `lib_dir`: `LIBRARY_FILE` there, or in its `deps/` when that one is
/// newer (cargo copies the library up beside the executables only when the `sbw-plant-fmu`
/// package itself is built, not when it is built as a dependency of `sbw`).
fn library(lib_dir: &Path) -> PathBuf {
    let top = lib_dir.join(LIBRARY_FILE);
    let deps = lib_dir.join("deps").join(LIBRARY_FILE);
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    match (modified(&top), modified(&deps)) {
        (Some(a), Some(b)) if b > a => deps,
        (None, Some(_)) => deps,
        _ => top,
    }
}

/// Writes the FMU; `lib_dir` holds the shared library. Every problem is one sentence (bad
/// input: exit status 2). Returns a line for the user.
pub fn export(opts: &ExportOptions, lib_dir: &Path) -> Result<String, String> {
    let platform = platform()?;
    if opts.out.extension().and_then(|e| e.to_str()) != Some("fmu") {
        return Err(format!(
            "--out {}: an FMU file name ends in .fmu",
            opts.out.display()
        ));
    }
    let (params_text, origin) = match opts.params.as_str() {
        "unladen" => (plant::params::UNLADEN_TOML.to_owned(), "bundled set".into()),
        "laden" => (plant::params::LADEN_TOML.to_owned(), "bundled set".into()),
        path => (
            std::fs::read_to_string(path)
                .map_err(|e| format!("--params: cannot read parameter file {path}: {e}"))?,
            format!("parameter file {path}"),
        ),
    };
    let vehicle = VehicleDefaults {
        speed_kmh: opts.speed_kmh,
        mu: opts.mu,
    };
    // Checked as the scenario keys are, before they are written into resources/vehicle.toml.
    let mut cfg = plant::PlantConfig::at_speed(opts.speed_kmh);
    cfg.mu = opts.mu;
    cfg.validate().map_err(|e| {
        let option = e.key.trim_start_matches("vehicle.").replace('_', "-");
        format!("--{option}: {}", e.reason)
    })?;
    let space = ParamSpace::new(&params_text, &origin, &vehicle.to_toml()).map_err(|e| {
        let one_line = e.split_whitespace().collect::<Vec<_>>().join(" ");
        format!("--params {}: {one_line}", opts.params)
    })?;
    let lib = library(lib_dir);
    let so = std::fs::read(&lib).map_err(|e| {
        format!(
            "the FMU's shared library {} is missing ({e}): build it with the workspace (`cargo build`, it is the sbw-plant-fmu crate) so it lies beside sbw",
            lib.display()
        )
    })?;
    let description = format!(
        "sbw-cosim plant (steer-by-wire vehicle), parameter set {}",
        opts.params
    );
    let model_description = xml::model_description(&space, &description);
    let vehicle_text = vehicle.to_toml();
    let file = std::fs::File::create(&opts.out)
        .map_err(|e| format!("--out {}: cannot create it: {e}", opts.out.display()))?;
    let write = |file: std::fs::File| -> zip::result::ZipResult<()> {
        let mut z = zip::ZipWriter::new(file);
        let o = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        let entries: [(String, &[u8]); 4] = [
            ("modelDescription.xml".into(), model_description.as_bytes()),
            (
                format!("binaries/{platform}/{MODEL_IDENTIFIER}.so"),
                so.as_slice(),
            ),
            (
                format!("resources/{PARAMS_RESOURCE}"),
                params_text.as_bytes(),
            ),
            (
                format!("resources/{VEHICLE_RESOURCE}"),
                vehicle_text.as_bytes(),
            ),
        ];
        for (name, bytes) in entries {
            z.start_file(name, o)?;
            z.write_all(bytes)?;
        }
        z.finish()?;
        Ok(())
    };
    write(file).map_err(|e| format!("--out {}: cannot write it: {e}", opts.out.display()))?;
    Ok(format!(
        "wrote {} (FMI 2.0 co-simulation, 1 ms step, {} parameters, parameter set {})",
        opts.out.display(),
        space.params.len(),
        opts.params
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rows::SignalRow;

    fn opts(dir: &Path) -> ExportOptions {
        ExportOptions {
            params: "laden".into(),
            speed_kmh: 100.0,
            mu: 0.9,
            out: dir.join("p.fmu"),
        }
    }

    #[test]
    fn fmu_variables_are_named_as_signal_columns() {
        let columns = SignalRow::COLUMNS;
        for name in sbw_plant_fmu::vars::INPUTS
            .iter()
            .map(|i| i.name)
            .chain(sbw_plant_fmu::vars::REAL_OUTPUTS.iter().map(|o| o.name))
            .chain([sbw_plant_fmu::vars::PLANT_STATUS])
        {
            assert!(
                columns.contains(&name),
                "{name} is not a signals.csv column"
            );
        }
    }

    #[test]
    fn a_missing_library_is_one_sentence() {
        let dir = tempfile::tempdir().unwrap();
        let e = export(&opts(dir.path()), dir.path()).unwrap_err();
        assert!(
            e.contains("shared library") && e.contains(LIBRARY_FILE),
            "{e}"
        );
        assert!(!dir.path().join("p.fmu").exists());
    }

    #[test]
    fn bad_parameters_name_the_option() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(LIBRARY_FILE), b"not a library").unwrap();
        let mut o = opts(dir.path());
        o.speed_kmh = -5.0;
        let e = export(&o, dir.path()).unwrap_err();
        assert!(e.starts_with("--speed-kmh"), "{e}");
        let mut o = opts(dir.path());
        o.params = dir.path().join("none.toml").display().to_string();
        let e = export(&o, dir.path()).unwrap_err();
        assert!(
            e.starts_with("--params") && e.contains("cannot read"),
            "{e}"
        );
        let mut o = opts(dir.path());
        o.out = dir.path().join("p.zip");
        assert!(export(&o, dir.path()).unwrap_err().contains(".fmu"));
        export(&opts(dir.path()), dir.path()).unwrap();
        // The laden set's values are the parameters' start values; the library is packed
        // under the model identifier.
        let mut z =
            zip::ZipArchive::new(std::fs::File::open(dir.path().join("p.fmu")).unwrap()).unwrap();
        let mut xml = String::new();
        std::io::Read::read_to_string(&mut z.by_name("modelDescription.xml").unwrap(), &mut xml)
            .unwrap();
        let mass = xml
            .lines()
            .find(|l| l.contains(r#"name="params.vehicle.mass_kg""#))
            .unwrap();
        assert!(mass.contains(r#"start="1600.0""#), "{mass}");
        assert!(z.by_name("binaries/linux64/sbw_plant.so").is_ok());
        assert!(z.by_name("resources/params.toml").is_ok());
    }
}
