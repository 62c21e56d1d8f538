<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="Floor"
  guid="{09f674a2-9363-48e6-9221-a0b8a73fcf8c}"
  description="Trivial FMU (y = u): the cost of the FMI calls alone, the floor of the benchmarks"
  generationTool="turtle-cosim"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="Floor"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true">
    <SourceFiles>
      <File name="fmu_framework.c"/>
      <File name="model.c"/>
    </SourceFiles>
  </CoSimulation>

  <UnitDefinitions>
    <Unit name="1"/>
  </UnitDefinitions>

  <LogCategories>
    <Category name="logEvents" description="Mode changes (only when debug logging is on)"/>
    <Category name="logStatusWarning" description="Warnings"/>
    <Category name="logStatusError" description="Errors, always logged"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>

  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous" description="Input, passed through">
      <Real unit="1" start="0"/>
    </ScalarVariable>
    <!-- 2 --> <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" initial="calculated" description="Output y = u">
      <Real unit="1"/>
    </ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies="1" dependenciesKind="fixed"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
