<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="DCMotor"
  guid="{b6934dba-6e4c-4fdc-9e56-26acb7f19f3a}"
  description="Maxon RE 40 150 W 24 V DC motor with 12:1 gearhead and a voltage- and current-limited amplifier"
  generationTool="turtle-cosim"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="DCMotor"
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
    <Unit name="Ohm"><BaseUnit kg="1" m="2" s="-3" A="-2"/></Unit>
    <Unit name="H"><BaseUnit kg="1" m="2" s="-2" A="-2"/></Unit>
    <Unit name="N.m/A"><BaseUnit kg="1" m="2" s="-2" A="-1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="N.m.s/rad"><BaseUnit kg="1" m="2" s="-1" rad="-1"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="W"><BaseUnit kg="1" m="2" s="-3"/></Unit>
  </UnitDefinitions>

  <LogCategories>
    <Category name="logEvents" description="Mode changes (only when debug logging is on)"/>
    <Category name="logStatusWarning" description="Warnings"/>
    <Category name="logStatusError" description="Errors, always logged"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>

  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="R" valueReference="0" causality="parameter" variability="fixed" description="Terminal resistance (Maxon RE 40 148867)">
      <Real unit="Ohm" start="0.299" min="0"/>
    </ScalarVariable>
    <!-- 2 --> <ScalarVariable name="L" valueReference="1" causality="parameter" variability="fixed" description="Terminal inductance">
      <Real unit="H" start="8.2e-05" min="0"/>
    </ScalarVariable>
    <!-- 3 --> <ScalarVariable name="k_t" valueReference="2" causality="parameter" variability="fixed" description="Torque constant; the back-EMF constant is equal in SI units (V.s/rad)">
      <Real unit="N.m/A" start="0.0302" min="0"/>
    </ScalarVariable>
    <!-- 4 --> <ScalarVariable name="J_rotor" valueReference="3" causality="parameter" variability="fixed" description="Rotor inertia; not integrated here: the plant's J_wheel includes gear_ratio^2*J_rotor (counted once)">
      <Real unit="kg.m2" start="1.42e-05" min="0"/>
    </ScalarVariable>
    <!-- 5 --> <ScalarVariable name="gear_ratio" valueReference="4" causality="parameter" variability="fixed" description="Gearhead reduction, motor speed / wheel speed">
      <Real unit="1" start="12.0" min="0"/>
    </ScalarVariable>
    <!-- 6 --> <ScalarVariable name="gear_efficiency" valueReference="5" causality="parameter" variability="fixed" description="Gearhead efficiency, applied in both power-flow directions">
      <Real unit="1" start="0.81" min="0" max="1"/>
    </ScalarVariable>
    <!-- 7 --> <ScalarVariable name="U_max" valueReference="6" causality="parameter" variability="fixed" description="Amplifier voltage saturation">
      <Real unit="V" start="24.0" min="0"/>
    </ScalarVariable>
    <!-- 8 --> <ScalarVariable name="I_max" valueReference="7" causality="parameter" variability="fixed" description="Amplifier current limit (assumed: peak current of a Maxon ESCON 50/5)">
      <Real unit="A" start="15.0" min="0"/>
    </ScalarVariable>
    <!-- 9 --> <ScalarVariable name="b_visc" valueReference="8" causality="parameter" variability="fixed" description="Viscous friction at the motor shaft">
      <Real unit="N.m.s/rad" start="2.6e-06" min="0"/>
    </ScalarVariable>
    <!-- 10 --> <ScalarVariable name="tau_coul" valueReference="9" causality="parameter" variability="fixed" description="Coulomb friction at the motor shaft">
      <Real unit="N.m" start="0.00207" min="0"/>
    </ScalarVariable>
    <!-- 11 --> <ScalarVariable name="w_coul" valueReference="10" causality="parameter" variability="fixed" description="Motor speed over which the Coulomb friction is regularised (tanh)">
      <Real unit="rad/s" start="1.0" min="0"/>
    </ScalarVariable>
    <!-- 12 --> <ScalarVariable name="U_cmd" valueReference="11" causality="input" variability="continuous" description="Commanded motor voltage (saturated at +-U_max)">
      <Real unit="V" start="0.0"/>
    </ScalarVariable>
    <!-- 13 --> <ScalarVariable name="w_wheel" valueReference="12" causality="input" variability="continuous" description="Gearbox output (wheel) angular speed, from the plant">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <!-- 14 --> <ScalarVariable name="tau_wheel" valueReference="13" causality="output" variability="continuous" initial="calculated" description="Torque on the wheel axle, mean over the last step">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- 15 --> <ScalarVariable name="i" valueReference="14" causality="output" variability="continuous" initial="calculated" description="Armature current at the end of the last step">
      <Real unit="A"/>
    </ScalarVariable>
    <!-- 16 --> <ScalarVariable name="w_motor" valueReference="15" causality="output" variability="continuous" initial="calculated" description="Motor shaft speed, gear_ratio * w_wheel">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- 17 --> <ScalarVariable name="P_elec" valueReference="16" causality="output" variability="continuous" initial="calculated" description="Electrical power drawn from the amplifier, mean over the last step">
      <Real unit="W"/>
    </ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies="13" dependenciesKind="fixed"/>
      <Unknown index="17" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
