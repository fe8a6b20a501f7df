//! The FMI 2.0 C ABI (`fmi2Functions.h`, co-simulation and the common functions), over
//! [`Instance`]. Every function catches panics (a panic never unwinds into the importer: it
//! becomes `fmi2Error` and the instance's error state), checks its pointers, and reports
//! every error through the importer's logger in one sentence.

use crate::model::{Instance, ParamSpace, Stepped, PARAMS_RESOURCE, VEHICLE_RESOURCE};
use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

/// `fmi2Status`.
pub type Fmi2Status = c_int;
/// `fmi2OK`.
pub const FMI2_OK: Fmi2Status = 0;
/// `fmi2Warning`.
pub const FMI2_WARNING: Fmi2Status = 1;
/// `fmi2Discard`.
pub const FMI2_DISCARD: Fmi2Status = 2;
/// `fmi2Error`.
pub const FMI2_ERROR: Fmi2Status = 3;
/// `fmi2Fatal` (never returned: a panic leaves only its own instance in the error state).
pub const FMI2_FATAL: Fmi2Status = 4;
/// `fmi2CoSimulation` of `fmi2Type`.
pub const FMI2_CO_SIMULATION: c_int = 1;

/// `fmi2Component`: a pointer to a [`Component`] made by [`fmi2Instantiate`].
pub type Fmi2Component = *mut c_void;
/// `fmi2ValueReference`.
pub type Fmi2ValueReference = c_uint;

/// `fmi2CallbackLogger` (printf-style, variadic).
pub type Fmi2Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, Fmi2Status, *const c_char, *const c_char, ...);

/// `fmi2CallbackFunctions`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct Fmi2CallbackFunctions {
    /// Logger (may be null).
    pub logger: Option<Fmi2Logger>,
    /// Not used: this FMU allocates with Rust's allocator (`canNotUseMemoryManagementFunctions`).
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    /// Not used (as above).
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    /// Not used: `fmi2DoStep` is synchronous.
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, Fmi2Status)>,
    /// Passed back to the logger.
    pub component_environment: *mut c_void,
}

/// One instance as the importer holds it.
pub struct Component {
    inst: Instance,
    name: CString,
    logger: Option<Fmi2Logger>,
    env: *mut c_void,
    debug_logging: bool,
}

impl Component {
    fn log(&self, status: Fmi2Status, msg: &str) {
        if status == FMI2_OK && !self.debug_logging {
            return;
        }
        log_to(self.logger, self.env, &self.name, status, msg);
    }

    /// `Ok` as fmi2OK, `Err` logged and fmi2Error.
    fn status(&mut self, r: Result<(), String>) -> Fmi2Status {
        match r {
            Ok(()) => FMI2_OK,
            Err(e) => {
                self.log(FMI2_ERROR, &e);
                FMI2_ERROR
            }
        }
    }
}

/// Calls the importer's logger with `msg` as the format (its `%` escaped, no arguments: safe
/// with printf-style loggers and with those that print the format as it is).
fn log_to(
    logger: Option<Fmi2Logger>,
    env: *mut c_void,
    name: &CStr,
    status: Fmi2Status,
    msg: &str,
) {
    let Some(logger) = logger else {
        return;
    };
    let category: &CStr = match status {
        FMI2_OK => c"logStatusOK",
        FMI2_WARNING => c"logStatusWarning",
        _ => c"logStatusError",
    };
    let text = msg.replace('%', "%%").replace('\0', " ");
    let Ok(text) = CString::new(text) else {
        return;
    };
    // SAFETY: the importer gave this logger for this instance; every pointer is to a
    // NUL-terminated string alive for the call, and the format has no conversions, so no
    // variadic argument is read.
    unsafe { logger(env, name.as_ptr(), status, category.as_ptr(), text.as_ptr()) };
}

/// Runs `f` on the component behind `c`; a null `c` or a panic is fmi2Error.
fn with_component(c: Fmi2Component, f: impl FnOnce(&mut Component) -> Fmi2Status) -> Fmi2Status {
    if c.is_null() {
        return FMI2_ERROR;
    }
    // SAFETY: a non-null fmi2Component is the pointer fmi2Instantiate returned (a leaked
    // Box<Component>) and not yet freed; FMI 2.0 forbids calling one instance from two threads
    // at once, so this is the only reference for the call.
    let comp = unsafe { &mut *c.cast::<Component>() };
    match catch_unwind(AssertUnwindSafe(|| f(comp))) {
        Ok(s) => s,
        Err(_) => {
            comp.inst.fail();
            let _ = catch_unwind(AssertUnwindSafe(|| {
                comp.log(
                    FMI2_ERROR,
                    "internal error (a panic in the FMU); the instance is in the error state",
                );
            }));
            FMI2_ERROR
        }
    }
}

/// A panic-free call without an instance (returns `fallback` on panic).
fn guarded<T>(fallback: T, f: impl FnOnce() -> T) -> T {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(fallback)
}

/// The slice of `n` elements at `p` (empty when `n` is 0, `None` for a null `p` with `n` > 0).
///
/// # Safety
/// When `n` > 0 and `p` is not null, `p` must point to `n` initialised elements that stay
/// valid and unaliased by writes for `'a`.
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        return Some(&[]);
    }
    if p.is_null() {
        return None;
    }
    // SAFETY: the caller's contract.
    Some(unsafe { std::slice::from_raw_parts(p, n) })
}

/// The mutable slice of `n` elements at `p`, as [`slice`].
///
/// # Safety
/// When `n` > 0 and `p` is not null, `p` must point to `n` writable elements, not aliased
/// for `'a`.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        return Some(&mut []);
    }
    if p.is_null() {
        return None;
    }
    // SAFETY: the caller's contract.
    Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// The string at `p` (None for null or not UTF-8).
///
/// # Safety
/// A non-null `p` must point to a NUL-terminated string valid for `'a`.
unsafe fn string<'a>(p: *const c_char) -> Option<&'a str> {
    if p.is_null() {
        return None;
    }
    // SAFETY: the caller's contract.
    unsafe { CStr::from_ptr(p) }.to_str().ok()
}

/// The directory of a `file:` URI (`file:///dir`, `file://localhost/dir`, `file:/dir`),
/// percent-decoded.
pub fn resource_dir(uri: &str) -> Result<PathBuf, String> {
    let rest = if let Some(r) = uri.strip_prefix("file://") {
        r.strip_prefix("localhost").unwrap_or(r)
    } else if let Some(r) = uri.strip_prefix("file:") {
        r
    } else {
        return Err(format!(
            "fmuResourceLocation must be a file: URI, got \"{uri}\""
        ));
    };
    if !rest.starts_with('/') {
        return Err(format!(
            "fmuResourceLocation must be a local file: URI, got \"{uri}\""
        ));
    }
    let b = rest.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = std::str::from_utf8(&b[i + 1..i + 3]).ok();
            if let Some(v) = hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    use std::os::unix::ffi::OsStringExt;
    Ok(PathBuf::from(std::ffi::OsString::from_vec(out)))
}

/// Reads the parameters from the resources directory at `uri`.
fn load_space(uri: &str) -> Result<ParamSpace, String> {
    let dir = resource_dir(uri)?;
    let read = |name: &str| {
        std::fs::read_to_string(dir.join(name))
            .map_err(|e| format!("cannot read resources/{name}: {e}"))
    };
    let origin = format!("resources/{PARAMS_RESOURCE}");
    ParamSpace::new(&read(PARAMS_RESOURCE)?, &origin, &read(VEHICLE_RESOURCE)?)
}

/// `fmi2GetTypesPlatform`.
#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// `fmi2GetVersion`.
#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// `fmi2Instantiate`: checks the type (co-simulation only), the GUID against the resources'
/// and reads the parameters; null on any problem, logged.
///
/// # Safety
/// The strings are null or NUL-terminated; `functions` is null or points to an
/// `fmi2CallbackFunctions` (copied here).
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    fmu_guid: *const c_char,
    fmu_resource_location: *const c_char,
    functions: *const Fmi2CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> Fmi2Component {
    guarded(std::ptr::null_mut(), || {
        // SAFETY: the importer's contract (above): null or a valid struct, copied at once.
        let cb = unsafe { functions.as_ref() }.copied();
        let (logger, env) = cb.map_or((None, std::ptr::null_mut()), |c| {
            (c.logger, c.component_environment)
        });
        // SAFETY: the importer's contract: null or NUL-terminated.
        let name = unsafe { string(instance_name) }.unwrap_or("sbw_plant");
        let cname = CString::new(name).unwrap_or_default();
        let fail = |msg: String| {
            log_to(logger, env, &cname, FMI2_ERROR, &msg);
            std::ptr::null_mut()
        };
        if fmu_type != FMI2_CO_SIMULATION {
            return fail(
                "fmi2Instantiate: this FMU supports co-simulation only (fmi2CoSimulation)".into(),
            );
        }
        // SAFETY: as above.
        let Some(uri) = (unsafe { string(fmu_resource_location) }) else {
            return fail("fmi2Instantiate: fmuResourceLocation is missing (the FMU reads its parameter set from resources/)".into());
        };
        let space = match load_space(uri) {
            Ok(s) => s,
            Err(e) => return fail(format!("fmi2Instantiate: {e}")),
        };
        // SAFETY: as above.
        let guid = unsafe { string(fmu_guid) }.unwrap_or("");
        if guid != space.guid() {
            return fail(format!(
                "fmi2Instantiate: GUID \"{guid}\" does not match this FMU's resources ({}): modelDescription.xml and resources/ are from different exports",
                space.guid()
            ));
        }
        let comp = Box::new(Component {
            inst: Instance::new(space),
            name: cname.clone(),
            logger,
            env,
            debug_logging: logging_on != 0,
        });
        Box::into_raw(comp).cast()
    })
}

/// `fmi2FreeInstance`.
///
/// # Safety
/// `c` is null or an instance of [`fmi2Instantiate`], not used after this call.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    if c.is_null() {
        return;
    }
    guarded((), || {
        // SAFETY: made by Box::into_raw in fmi2Instantiate; the importer frees it once.
        drop(unsafe { Box::from_raw(c.cast::<Component>()) });
    });
}

/// `fmi2SetDebugLogging` (categories are not used: this FMU logs errors and warnings always,
/// and with logging on also its informational messages).
#[no_mangle]
pub extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    logging_on: c_int,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Fmi2Status {
    with_component(c, |comp| {
        comp.debug_logging = logging_on != 0;
        FMI2_OK
    })
}

/// `fmi2SetupExperiment`: the start time (the stop time and tolerance are not needed).
#[no_mangle]
pub extern "C" fn fmi2SetupExperiment(
    c: Fmi2Component,
    _tolerance_defined: c_int,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: c_int,
    _stop_time: f64,
) -> Fmi2Status {
    with_component(c, |comp| {
        let r = comp.inst.setup_experiment(start_time);
        comp.status(r)
    })
}

/// `fmi2EnterInitializationMode`.
#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with_component(c, |comp| {
        let r = comp.inst.enter_initialization();
        comp.status(r)
    })
}

/// `fmi2ExitInitializationMode`: builds the plant from the parameters.
#[no_mangle]
pub extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with_component(c, |comp| {
        let r = comp.inst.exit_initialization();
        comp.status(r)
    })
}

/// `fmi2Terminate`.
#[no_mangle]
pub extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status {
    with_component(c, |comp| {
        let r = comp.inst.terminate();
        comp.status(r)
    })
}

/// `fmi2Reset`: back to the exported defaults, as after fmi2Instantiate.
#[no_mangle]
pub extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status {
    with_component(c, |comp| {
        comp.inst.reset();
        FMI2_OK
    })
}

/// Applies `f` to each (value reference, value) pair; stops at the first error.
fn for_each<T: Copy>(
    comp: &mut Component,
    what: &str,
    vr: &[Fmi2ValueReference],
    value: Option<&mut [T]>,
    mut f: impl FnMut(&mut Instance, u32, &mut T) -> Result<(), String>,
) -> Fmi2Status {
    let Some(value) = value else {
        comp.log(FMI2_ERROR, &format!("{what}: the value array is null"));
        return FMI2_ERROR;
    };
    for (r, v) in vr.iter().zip(value.iter_mut()) {
        if let Err(e) = f(&mut comp.inst, *r, v) {
            comp.log(FMI2_ERROR, &e);
            return FMI2_ERROR;
        }
    }
    FMI2_OK
}

/// `fmi2GetReal`.
///
/// # Safety
/// `vr` and `value` point to `nvr` elements (or `nvr` is 0).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut f64,
) -> Fmi2Status {
    with_component(c, |comp| {
        // SAFETY: the caller's contract: nvr elements each.
        let (vr, value) = unsafe { (slice(vr, nvr), slice_mut(value, nvr)) };
        let Some(vr) = vr else {
            comp.log(FMI2_ERROR, "fmi2GetReal: the value reference array is null");
            return FMI2_ERROR;
        };
        for_each(comp, "fmi2GetReal", vr, value, |inst, r, v| {
            *v = inst.get_real(r)?;
            Ok(())
        })
    })
}

/// `fmi2SetReal`.
///
/// # Safety
/// `vr` and `value` point to `nvr` elements (or `nvr` is 0).
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const f64,
) -> Fmi2Status {
    with_component(c, |comp| {
        // SAFETY: the caller's contract: nvr elements each.
        let (vr, value) = unsafe { (slice(vr, nvr), slice(value, nvr)) };
        let Some(vr) = vr else {
            comp.log(FMI2_ERROR, "fmi2SetReal: the value reference array is null");
            return FMI2_ERROR;
        };
        let Some(value) = value else {
            comp.log(FMI2_ERROR, "fmi2SetReal: the value array is null");
            return FMI2_ERROR;
        };
        for (r, v) in vr.iter().zip(value) {
            if let Err(e) = comp.inst.set_real(*r, *v) {
                comp.log(FMI2_ERROR, &e);
                return FMI2_ERROR;
            }
        }
        FMI2_OK
    })
}

/// `fmi2GetInteger` (`plant_status`).
///
/// # Safety
/// `vr` and `value` point to `nvr` elements (or `nvr` is 0).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut c_int,
) -> Fmi2Status {
    with_component(c, |comp| {
        // SAFETY: the caller's contract: nvr elements each.
        let (vr, value) = unsafe { (slice(vr, nvr), slice_mut(value, nvr)) };
        let Some(vr) = vr else {
            comp.log(
                FMI2_ERROR,
                "fmi2GetInteger: the value reference array is null",
            );
            return FMI2_ERROR;
        };
        for_each(comp, "fmi2GetInteger", vr, value, |inst, r, v| {
            *v = inst.get_integer(r)?;
            Ok(())
        })
    })
}

/// The error of a call on a type this FMU has no variables of (fine with `nvr` = 0).
fn no_variables(c: Fmi2Component, what: &str, nvr: usize) -> Fmi2Status {
    with_component(c, |comp| {
        if nvr == 0 {
            return FMI2_OK;
        }
        comp.log(
            FMI2_ERROR,
            &format!("{what}: this FMU has no variables of this type"),
        );
        FMI2_ERROR
    })
}

/// `fmi2SetInteger` (no settable Integer variables).
#[no_mangle]
pub extern "C" fn fmi2SetInteger(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    nvr: usize,
    _value: *const c_int,
) -> Fmi2Status {
    no_variables(c, "fmi2SetInteger", nvr)
}

/// `fmi2GetBoolean` (no Boolean variables).
#[no_mangle]
pub extern "C" fn fmi2GetBoolean(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    nvr: usize,
    _value: *mut c_int,
) -> Fmi2Status {
    no_variables(c, "fmi2GetBoolean", nvr)
}

/// `fmi2SetBoolean` (no Boolean variables).
#[no_mangle]
pub extern "C" fn fmi2SetBoolean(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    nvr: usize,
    _value: *const c_int,
) -> Fmi2Status {
    no_variables(c, "fmi2SetBoolean", nvr)
}

/// `fmi2GetString` (no String variables).
#[no_mangle]
pub extern "C" fn fmi2GetString(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    nvr: usize,
    _value: *mut *const c_char,
) -> Fmi2Status {
    no_variables(c, "fmi2GetString", nvr)
}

/// `fmi2SetString` (no String variables).
#[no_mangle]
pub extern "C" fn fmi2SetString(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    nvr: usize,
    _value: *const *const c_char,
) -> Fmi2Status {
    no_variables(c, "fmi2SetString", nvr)
}

/// An optional capability this FMU does not have (its modelDescription.xml says so).
fn unsupported(c: Fmi2Component, what: &str) -> Fmi2Status {
    with_component(c, |comp| {
        comp.log(
            FMI2_ERROR,
            &format!("{what}: not supported by this FMU (see its modelDescription.xml)"),
        );
        FMI2_ERROR
    })
}

/// `fmi2GetFMUstate` (not supported: canGetAndSetFMUstate = false).
#[no_mangle]
pub extern "C" fn fmi2GetFMUstate(c: Fmi2Component, _state: *mut *mut c_void) -> Fmi2Status {
    unsupported(c, "fmi2GetFMUstate")
}

/// `fmi2SetFMUstate` (not supported).
#[no_mangle]
pub extern "C" fn fmi2SetFMUstate(c: Fmi2Component, _state: *mut c_void) -> Fmi2Status {
    unsupported(c, "fmi2SetFMUstate")
}

/// `fmi2FreeFMUstate` (not supported).
#[no_mangle]
pub extern "C" fn fmi2FreeFMUstate(c: Fmi2Component, _state: *mut *mut c_void) -> Fmi2Status {
    unsupported(c, "fmi2FreeFMUstate")
}

/// `fmi2SerializedFMUstateSize` (not supported).
#[no_mangle]
pub extern "C" fn fmi2SerializedFMUstateSize(
    c: Fmi2Component,
    _state: *mut c_void,
    _size: *mut usize,
) -> Fmi2Status {
    unsupported(c, "fmi2SerializedFMUstateSize")
}

/// `fmi2SerializeFMUstate` (not supported).
#[no_mangle]
pub extern "C" fn fmi2SerializeFMUstate(
    c: Fmi2Component,
    _state: *mut c_void,
    _bytes: *mut c_char,
    _size: usize,
) -> Fmi2Status {
    unsupported(c, "fmi2SerializeFMUstate")
}

/// `fmi2DeSerializeFMUstate` (not supported).
#[no_mangle]
pub extern "C" fn fmi2DeSerializeFMUstate(
    c: Fmi2Component,
    _bytes: *const c_char,
    _size: usize,
    _state: *mut *mut c_void,
) -> Fmi2Status {
    unsupported(c, "fmi2DeSerializeFMUstate")
}

/// `fmi2GetDirectionalDerivative` (not supported).
#[no_mangle]
pub extern "C" fn fmi2GetDirectionalDerivative(
    c: Fmi2Component,
    _unknown: *const Fmi2ValueReference,
    _n_unknown: usize,
    _known: *const Fmi2ValueReference,
    _n_known: usize,
    _dv_known: *const f64,
    _dv_unknown: *mut f64,
) -> Fmi2Status {
    unsupported(c, "fmi2GetDirectionalDerivative")
}

/// `fmi2SetRealInputDerivatives` (not supported: canInterpolateInputs = false).
#[no_mangle]
pub extern "C" fn fmi2SetRealInputDerivatives(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    _nvr: usize,
    _order: *const c_int,
    _value: *const f64,
) -> Fmi2Status {
    unsupported(c, "fmi2SetRealInputDerivatives")
}

/// `fmi2GetRealOutputDerivatives` (not supported: maxOutputDerivativeOrder = 0).
#[no_mangle]
pub extern "C" fn fmi2GetRealOutputDerivatives(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    _nvr: usize,
    _order: *const c_int,
    _value: *mut f64,
) -> Fmi2Status {
    unsupported(c, "fmi2GetRealOutputDerivatives")
}

/// `fmi2DoStep`: one 1 ms plant cycle; any other step size is fmi2Error. A step in which the
/// plant froze (non-finite or exploding state) is fmi2Warning, naming the state.
#[no_mangle]
pub extern "C" fn fmi2DoStep(
    c: Fmi2Component,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: c_int,
) -> Fmi2Status {
    with_component(c, |comp| {
        match comp
            .inst
            .do_step(current_communication_point, communication_step_size)
        {
            Ok(Stepped::Ok) => FMI2_OK,
            Ok(Stepped::Froze) => {
                let msg = format!(
                    "fmi2DoStep: the plant state {} became non-finite or implausible at t = {} s; the outputs hold its last good value (plant_status)",
                    comp.inst.bad_state(),
                    current_communication_point + communication_step_size
                );
                comp.log(FMI2_WARNING, &msg);
                FMI2_WARNING
            }
            Err(e) => {
                comp.log(FMI2_ERROR, &e);
                FMI2_ERROR
            }
        }
    })
}

/// `fmi2CancelStep` (steps are synchronous: nothing to cancel).
#[no_mangle]
pub extern "C" fn fmi2CancelStep(c: Fmi2Component) -> Fmi2Status {
    unsupported(c, "fmi2CancelStep")
}

/// `fmi2GetStatus` (steps are synchronous: nothing is pending).
#[no_mangle]
pub extern "C" fn fmi2GetStatus(c: Fmi2Component, _kind: c_int, _value: *mut c_int) -> Fmi2Status {
    status_query(c, "fmi2GetStatus")
}

/// `fmi2GetRealStatus`.
#[no_mangle]
pub extern "C" fn fmi2GetRealStatus(
    c: Fmi2Component,
    _kind: c_int,
    _value: *mut f64,
) -> Fmi2Status {
    status_query(c, "fmi2GetRealStatus")
}

/// `fmi2GetIntegerStatus`.
#[no_mangle]
pub extern "C" fn fmi2GetIntegerStatus(
    c: Fmi2Component,
    _kind: c_int,
    _value: *mut c_int,
) -> Fmi2Status {
    status_query(c, "fmi2GetIntegerStatus")
}

/// `fmi2GetBooleanStatus`.
#[no_mangle]
pub extern "C" fn fmi2GetBooleanStatus(
    c: Fmi2Component,
    _kind: c_int,
    _value: *mut c_int,
) -> Fmi2Status {
    status_query(c, "fmi2GetBooleanStatus")
}

/// `fmi2GetStringStatus`.
#[no_mangle]
pub extern "C" fn fmi2GetStringStatus(
    c: Fmi2Component,
    _kind: c_int,
    _value: *mut *const c_char,
) -> Fmi2Status {
    status_query(c, "fmi2GetStringStatus")
}

/// The status queries are only meaningful after fmi2Pending, which this FMU never returns.
fn status_query(c: Fmi2Component, what: &str) -> Fmi2Status {
    with_component(c, |comp| {
        comp.log(
            FMI2_DISCARD,
            &format!("{what}: fmi2DoStep is synchronous, there is no pending step to ask about"),
        );
        FMI2_DISCARD
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris() {
        for (uri, dir) in [
            ("file:///tmp/a%20b/resources", "/tmp/a b/resources"),
            ("file://localhost/r", "/r"),
            ("file:/r/", "/r/"),
            ("file:///r%2", "/r%2"),
        ] {
            assert_eq!(resource_dir(uri).unwrap(), PathBuf::from(dir), "{uri}");
        }
        assert!(resource_dir("http://x/r").is_err());
        assert!(resource_dir("file://host/r").is_err());
    }

    #[test]
    fn null_pointers_are_errors_not_crashes() {
        assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 0.001, 0), FMI2_ERROR);
        // SAFETY: null arguments are what is tested; the functions check them.
        unsafe {
            assert!(fmi2Instantiate(
                std::ptr::null(),
                FMI2_CO_SIMULATION,
                std::ptr::null(),
                std::ptr::null(),
                std::ptr::null(),
                0,
                0
            )
            .is_null());
            assert_eq!(
                fmi2GetReal(
                    std::ptr::null_mut(),
                    std::ptr::null(),
                    1,
                    std::ptr::null_mut()
                ),
                FMI2_ERROR
            );
            fmi2FreeInstance(std::ptr::null_mut());
        }
    }
}
