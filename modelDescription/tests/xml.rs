//! Reading a hand-written FMI 2.0 description, and writing then reading back our own types.

use model_description::*;

/// A small FMI 2.0 Co-Simulation description written by hand after the standard's examples
/// (a bouncing ball with an enumeration and units), with a vendor annotation the types skip.
const HAND_WRITTEN: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="BouncingBall" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f003}"
    description="A ball" generationTool="hand" variableNamingConvention="structured" numberOfEventIndicators="1">
  <CoSimulation modelIdentifier="BouncingBall" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/><DisplayUnit name="deg" factor="57.29577951308232"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Mode"><Enumeration><Item name="free" value="1"/><Item name="stuck" value="2" description="at rest"/></Enumeration></SimpleType>
    <SimpleType name="Position"><Real quantity="Length" unit="m"/></SimpleType>
  </TypeDefinitions>
  <LogCategories><Category name="logEvents" description="Events"/><Category name="logStatusError"/></LogCategories>
  <DefaultExperiment startTime="0" stopTime="3" stepSize="0.01"/>
  <VendorAnnotations><Tool name="x"><anything/></Tool></VendorAnnotations>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="h" valueReference="1" causality="output" variability="continuous" initial="exact"><Real declaredType="Position" start="1"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="3" causality="parameter" variability="fixed" initial="exact"><Real unit="m/s2" start="-9.81" min="-20" max="0"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="4" causality="parameter" variability="tunable"><Integer start="3" min="1"/></ScalarVariable>
    <ScalarVariable name="on" valueReference="5" causality="input" variability="discrete"><Boolean start="true"/></ScalarVariable>
    <ScalarVariable name="mode" valueReference="6" causality="parameter" variability="fixed"><Enumeration declaredType="Mode" start="1"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="7" causality="parameter" variability="fixed"><String start="ball"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="2" dependencies="3 4"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"#;

#[test]
fn reads_a_hand_written_description() {
    let md = ModelDescription::from_xml(HAND_WRITTEN).unwrap();
    assert_eq!(md.fmi_version, "2.0");
    assert_eq!(md.model_name, "BouncingBall");
    assert_eq!(md.number_of_event_indicators, Some(1));
    let cs = md.co_simulation.as_ref().unwrap();
    assert_eq!(cs.model_identifier, "BouncingBall");
    assert_eq!(cs.can_get_and_set_fmu_state, Some(true));
    assert_eq!(cs.needs_execution_tool, None);
    let units = &md.unit_definitions.as_ref().unwrap().units;
    assert_eq!(units[1].base_unit.as_ref().unwrap().s, Some(-2));
    assert_eq!(units[2].display_units[0].factor, Some(57.29577951308232));
    let types = &md.type_definitions.as_ref().unwrap().simple_types;
    match &types[0].kind {
        SimpleTypeKind::Enumeration(e) => {
            assert_eq!(e.items.len(), 2);
            assert_eq!(e.items[1].description.as_deref(), Some("at rest"));
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(&types[1].kind, SimpleTypeKind::Real(r) if r.unit.as_deref() == Some("m")));
    let vars = &md.model_variables.variables;
    assert_eq!(vars.len(), 7);
    let (index, g) = md.variable("g").unwrap();
    assert_eq!(index, 3);
    assert_eq!(g.causality, Some(Causality::Parameter));
    assert_eq!(g.variability, Some(Variability::Fixed));
    match &g.kind {
        VariableKind::Real(r) => assert_eq!(
            (r.start, r.min, r.max),
            (Some(-9.81), Some(-20.0), Some(0.0))
        ),
        other => panic!("{other:?}"),
    }
    assert!(matches!(&vars[3].kind, VariableKind::Integer(i) if i.start == Some(3)));
    assert!(matches!(&vars[4].kind, VariableKind::Boolean(b) if b.start == Some(true)));
    assert!(matches!(&vars[5].kind, VariableKind::Enumeration(e) if e.declared_type == "Mode"));
    assert!(matches!(&vars[6].kind, VariableKind::String(s) if s.start.as_deref() == Some("ball")));
    let ms = &md.model_structure;
    assert_eq!(
        ms.outputs.as_ref().unwrap().unknowns[0].dependencies,
        Some(vec![])
    );
    assert_eq!(
        ms.initial_unknowns.as_ref().unwrap().unknowns[0].dependencies,
        Some(vec![3, 4])
    );
    assert_eq!(md.default_experiment.as_ref().unwrap().stop_time, Some(3.0));
}

#[test]
fn round_trips_through_xml() {
    let md = ModelDescription::from_xml(HAND_WRITTEN).unwrap();
    let text = md.to_xml().unwrap();
    assert!(text.starts_with("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiModelDescription"));
    assert!(
        text.contains(r#"dependencies="""#),
        "an empty list stays explicit: {text}"
    );
    let back = ModelDescription::from_xml(&text).unwrap();
    assert_eq!(back, md);
    // And a value that needs escaping survives.
    let mut odd = md.clone();
    odd.description = Some("x < 1 & \"y\" > 'z'".into());
    assert_eq!(
        ModelDescription::from_xml(&odd.to_xml().unwrap()).unwrap(),
        odd
    );
}

#[test]
fn malformed_xml_is_an_error() {
    assert!(ModelDescription::from_xml("<fmiModelDescription fmiVersion=\"2.0\">").is_err());
    assert!(ModelDescription::from_xml("not xml").is_err());
    let bad_index = HAND_WRITTEN.replace(r#"dependencies="3 4""#, r#"dependencies="3 x""#);
    assert!(ModelDescription::from_xml(&bad_index).is_err());
}
