//! modelDescription.xml, generated from the variable table ([`crate::vars`]) and the
//! parameters of one export ([`ParamSpace`]).

use crate::model::{ParamSpace, STEP_SIZE_S};
use crate::vars::{INPUTS, PLANT_STATUS, REAL_OUTPUTS, VR_OUTPUT0, VR_PARAM0, VR_PLANT_STATUS};
use crate::MODEL_IDENTIFIER;
use std::collections::BTreeSet;
use std::fmt::Write as _;

fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            _ => o.push(c),
        }
    }
    o
}

/// A double as xs:double text that reads back as the same bits.
fn num(v: f64) -> String {
    format!("{v:?}")
}

/// The modelDescription.xml of an export with parameters `space`; `description` names the
/// parameter set (free text).
pub fn model_description(space: &ParamSpace, description: &str) -> String {
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{MODEL_IDENTIFIER}" guid="{}" description="{}" version="{}" generationTool="sbw fmu export {}" variableNamingConvention="structured" numberOfEventIndicators="0">"#,
        space.guid(),
        esc(description),
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
    );
    // Fixed 1 ms step, no FMU state copies, no input interpolation: what the plant's step code
    // is (discretised for one period, inputs held over it).
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>"#
    );
    let mut units: BTreeSet<&str> = BTreeSet::new();
    units.extend(INPUTS.iter().map(|i| i.unit));
    units.extend(REAL_OUTPUTS.iter().map(|o| o.unit));
    units.extend(space.params.iter().filter_map(|p| p.unit));
    let _ = writeln!(x, "  <UnitDefinitions>");
    for u in &units {
        let _ = writeln!(x, r#"    <Unit name="{}"/>"#, esc(u));
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0.0" stepSize="{}"/>"#,
        num(STEP_SIZE_S)
    );
    let _ = writeln!(x, "  <ModelVariables>");
    // Indices (1-based, in this order) for ModelStructure.
    let mut index = 0usize;
    let starts = space.starts();
    for (vr, i) in INPUTS.iter().enumerate() {
        index += 1;
        let start = if i.name == "speed_target" {
            starts[0] / 3.6
        } else {
            0.0
        };
        let _ = writeln!(
            x,
            r#"    <!-- {index} --><ScalarVariable name="{}" valueReference="{vr}" causality="input" variability="continuous" description="{}"><Real start="{}" unit="{}"/></ScalarVariable>"#,
            i.name,
            esc(i.description),
            num(start),
            esc(i.unit)
        );
    }
    let mut outputs = Vec::new();
    for (k, o) in REAL_OUTPUTS.iter().enumerate() {
        index += 1;
        outputs.push(index);
        let _ = writeln!(
            x,
            r#"    <!-- {index} --><ScalarVariable name="{}" valueReference="{}" causality="output" variability="continuous" initial="calculated" description="{}"><Real unit="{}"/></ScalarVariable>"#,
            o.name,
            VR_OUTPUT0 + k as u32,
            esc(o.description),
            esc(o.unit)
        );
    }
    index += 1;
    outputs.push(index);
    let _ = writeln!(
        x,
        r#"    <!-- {index} --><ScalarVariable name="{PLANT_STATUS}" valueReference="{VR_PLANT_STATUS}" causality="output" variability="discrete" initial="calculated" description="PlantStatus code: 0 ok; non-zero: the state froze at its last good value"><Integer/></ScalarVariable>"#
    );
    for (k, p) in space.params.iter().enumerate() {
        index += 1;
        let unit = p
            .unit
            .map(|u| format!(r#" unit="{}""#, esc(u)))
            .unwrap_or_default();
        let _ = writeln!(
            x,
            r#"    <!-- {index} --><ScalarVariable name="{}" valueReference="{}" causality="parameter" variability="fixed" initial="exact" description="{}"><Real start="{}"{unit}/></ScalarVariable>"#,
            esc(&p.name),
            VR_PARAM0 + k as u32,
            esc(&p.description),
            num(p.start)
        );
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let _ = writeln!(x, "    <Outputs>");
    for i in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
    }
    let _ = writeln!(x, "    </Outputs>");
    let _ = writeln!(x, "    <InitialUnknowns>");
    for i in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
    }
    let _ = writeln!(x, "    </InitialUnknowns>");
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}
