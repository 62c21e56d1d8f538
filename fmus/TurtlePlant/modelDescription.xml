<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="TurtlePlant"
  guid="{38cc8296-de9a-4e80-b844-a3fa42989ec7}"
  description="Planar rigid body of the Turtle on three omniwheels with Burckhardt tyre slip, load transfer and an ideal accelerometer"
  generationTool="turtle-cosim"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="TurtlePlant"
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
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad/s2"><BaseUnit rad="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
  </UnitDefinitions>

  <LogCategories>
    <Category name="logEvents" description="Mode changes (only when debug logging is on)"/>
    <Category name="logStatusWarning" description="Warnings"/>
    <Category name="logStatusError" description="Errors, always logged"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>

  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="m" valueReference="0" causality="parameter" variability="fixed" description="Mass of the robot (assumption, MSL size)">
      <Real unit="kg" start="30.0" min="0"/>
    </ScalarVariable>
    <!-- 2 --> <ScalarVariable name="J_z" valueReference="1" causality="parameter" variability="fixed" description="Yaw moment of inertia about the centre of mass">
      <Real unit="kg.m2" start="0.5" min="0"/>
    </ScalarVariable>
    <!-- 3 --> <ScalarVariable name="r_wheel" valueReference="2" causality="parameter" variability="fixed" description="Omniwheel radius">
      <Real unit="m" start="0.05" min="0"/>
    </ScalarVariable>
    <!-- 4 --> <ScalarVariable name="R[1]" valueReference="3" causality="parameter" variability="fixed" description="Distance of wheel 1 from the centre (report eq. 2.1)">
      <Real unit="m" start="0.2" min="0"/>
    </ScalarVariable>
    <!-- 5 --> <ScalarVariable name="R[2]" valueReference="4" causality="parameter" variability="fixed" description="Distance of wheel 2 from the centre">
      <Real unit="m" start="0.2" min="0"/>
    </ScalarVariable>
    <!-- 6 --> <ScalarVariable name="R[3]" valueReference="5" causality="parameter" variability="fixed" description="Distance of wheel 3 from the centre">
      <Real unit="m" start="0.2" min="0"/>
    </ScalarVariable>
    <!-- 7 --> <ScalarVariable name="J_wheel" valueReference="6" causality="parameter" variability="fixed" description="Wheel inertia about its axle incl. gear_ratio^2*J_rotor of the motor (counted only here): 5.0e-4 + 144*1.42e-5">
      <Real unit="kg.m2" start="0.002545" min="0"/>
    </ScalarVariable>
    <!-- 8 --> <ScalarVariable name="h_cog" valueReference="7" causality="parameter" variability="fixed" description="Height of the centre of mass above the ground, for load transfer (assumption)">
      <Real unit="m" start="0.12" min="0"/>
    </ScalarVariable>
    <!-- 9 --> <ScalarVariable name="mu.c1" valueReference="8" causality="parameter" variability="fixed" description="Burckhardt friction curve mu = c1 (1 - exp(-c2 slip)) - c3 slip: c1">
      <Real unit="1" start="0.875" min="0"/>
    </ScalarVariable>
    <!-- 10 --> <ScalarVariable name="mu.c2" valueReference="9" causality="parameter" variability="fixed" description="Burckhardt c2">
      <Real unit="1" start="23.99" min="0"/>
    </ScalarVariable>
    <!-- 11 --> <ScalarVariable name="mu.c3" valueReference="10" causality="parameter" variability="fixed" description="Burckhardt c3">
      <Real unit="1" start="0.355" min="0"/>
    </ScalarVariable>
    <!-- 12 --> <ScalarVariable name="mu_roller" valueReference="11" causality="parameter" variability="fixed" description="Friction coefficient of the free rollers (roller direction)">
      <Real unit="1" start="0.02" min="0"/>
    </ScalarVariable>
    <!-- 13 --> <ScalarVariable name="v_eps" valueReference="12" causality="parameter" variability="fixed" description="Speed below which slip and roller friction are regularised">
      <Real unit="m/s" start="0.02" min="0"/>
    </ScalarVariable>
    <!-- 14 --> <ScalarVariable name="g" valueReference="13" causality="parameter" variability="fixed" description="Gravitational acceleration">
      <Real unit="m/s2" start="9.81" min="0"/>
    </ScalarVariable>
    <!-- 15 --> <ScalarVariable name="acc.r[1]" valueReference="14" causality="parameter" variability="fixed" description="Accelerometer mount point, local x">
      <Real unit="m" start="0.12"/>
    </ScalarVariable>
    <!-- 16 --> <ScalarVariable name="acc.r[2]" valueReference="15" causality="parameter" variability="fixed" description="Accelerometer mount point, local y">
      <Real unit="m" start="-0.05"/>
    </ScalarVariable>
    <!-- 17 --> <ScalarVariable name="acc.r[3]" valueReference="16" causality="parameter" variability="fixed" description="Accelerometer mount point, height above the centre of mass plane (no effect in planar motion)">
      <Real unit="m" start="0.1"/>
    </ScalarVariable>
    <!-- 18 --> <ScalarVariable name="acc.rpy[1]" valueReference="17" causality="parameter" variability="fixed" description="Accelerometer roll; sensor->body rotation C = Rz(yaw) Ry(pitch) Rx(roll)">
      <Real unit="rad" start="0.3"/>
    </ScalarVariable>
    <!-- 19 --> <ScalarVariable name="acc.rpy[2]" valueReference="18" causality="parameter" variability="fixed" description="Accelerometer pitch (-pi/2: the sensor x axis is the body z axis)">
      <Real unit="rad" start="-1.5707963267948966"/>
    </ScalarVariable>
    <!-- 20 --> <ScalarVariable name="acc.rpy[3]" valueReference="19" causality="parameter" variability="fixed" description="Accelerometer yaw">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <!-- 21 --> <ScalarVariable name="x0" valueReference="20" causality="parameter" variability="fixed" description="Initial x position (global)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 22 --> <ScalarVariable name="y0" valueReference="21" causality="parameter" variability="fixed" description="Initial y position (global)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 23 --> <ScalarVariable name="phi0" valueReference="22" causality="parameter" variability="fixed" description="Initial heading">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <!-- 24 --> <ScalarVariable name="n_substeps" valueReference="23" causality="parameter" variability="fixed" description="Internal integration steps per 1 ms">
      <Integer start="20" min="1" max="10000"/>
    </ScalarVariable>
    <!-- 25 --> <ScalarVariable name="wheel[1].tau" valueReference="24" causality="input" variability="continuous" description="Torque on wheel 1's axle (from its motor), positive drives along d_1">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <!-- 26 --> <ScalarVariable name="wheel[2].tau" valueReference="25" causality="input" variability="continuous" description="Torque on wheel 2's axle">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <!-- 27 --> <ScalarVariable name="wheel[3].tau" valueReference="26" causality="input" variability="continuous" description="Torque on wheel 3's axle">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <!-- 28 --> <ScalarVariable name="wheel[1].mu_scale" valueReference="27" causality="input" variability="continuous" description="Surface factor under wheel 1, multiplies drive and roller friction (1 = nominal)">
      <Real unit="1" start="1.0" min="0"/>
    </ScalarVariable>
    <!-- 29 --> <ScalarVariable name="wheel[2].mu_scale" valueReference="28" causality="input" variability="continuous" description="Surface factor under wheel 2">
      <Real unit="1" start="1.0" min="0"/>
    </ScalarVariable>
    <!-- 30 --> <ScalarVariable name="wheel[3].mu_scale" valueReference="29" causality="input" variability="continuous" description="Surface factor under wheel 3">
      <Real unit="1" start="1.0" min="0"/>
    </ScalarVariable>
    <!-- 31 --> <ScalarVariable name="F_ext[1]" valueReference="30" causality="input" variability="continuous" description="External force at the centre of mass, global x (e.g. an opponent)">
      <Real unit="N" start="0.0"/>
    </ScalarVariable>
    <!-- 32 --> <ScalarVariable name="F_ext[2]" valueReference="31" causality="input" variability="continuous" description="External force at the centre of mass, global y">
      <Real unit="N" start="0.0"/>
    </ScalarVariable>
    <!-- 33 --> <ScalarVariable name="M_ext" valueReference="32" causality="input" variability="continuous" description="External moment about the vertical axis">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <!-- 34 --> <ScalarVariable name="x" valueReference="33" causality="output" variability="continuous" initial="calculated" description="Position x, global frame">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 35 --> <ScalarVariable name="y" valueReference="34" causality="output" variability="continuous" initial="calculated" description="Position y, global frame">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 36 --> <ScalarVariable name="phi" valueReference="35" causality="output" variability="continuous" initial="calculated" description="Heading">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- 37 --> <ScalarVariable name="vx" valueReference="36" causality="output" variability="continuous" initial="calculated" description="Velocity x, global frame">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 38 --> <ScalarVariable name="vy" valueReference="37" causality="output" variability="continuous" initial="calculated" description="Velocity y, global frame">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 39 --> <ScalarVariable name="phidot" valueReference="38" causality="output" variability="continuous" initial="calculated" description="Yaw rate">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- 40 --> <ScalarVariable name="ax" valueReference="39" causality="output" variability="continuous" initial="calculated" description="True acceleration x, global frame">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 41 --> <ScalarVariable name="ay" valueReference="40" causality="output" variability="continuous" initial="calculated" description="True acceleration y, global frame">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 42 --> <ScalarVariable name="phiddot" valueReference="41" causality="output" variability="continuous" initial="calculated" description="True yaw acceleration">
      <Real unit="rad/s2"/>
    </ScalarVariable>
    <!-- 43 --> <ScalarVariable name="wheel[1].angle" valueReference="42" causality="output" variability="continuous" initial="calculated" description="Angle of wheel 1 (for its encoder)">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- 44 --> <ScalarVariable name="wheel[2].angle" valueReference="43" causality="output" variability="continuous" initial="calculated" description="Angle of wheel 2 (for its encoder)">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- 45 --> <ScalarVariable name="wheel[3].angle" valueReference="44" causality="output" variability="continuous" initial="calculated" description="Angle of wheel 3 (for its encoder)">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- 46 --> <ScalarVariable name="wheel[1].w" valueReference="45" causality="output" variability="continuous" initial="calculated" description="Angular speed of wheel 1">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- 47 --> <ScalarVariable name="wheel[2].w" valueReference="46" causality="output" variability="continuous" initial="calculated" description="Angular speed of wheel 2">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- 48 --> <ScalarVariable name="wheel[3].w" valueReference="47" causality="output" variability="continuous" initial="calculated" description="Angular speed of wheel 3">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- 49 --> <ScalarVariable name="wheel[1].slip" valueReference="48" causality="output" variability="continuous" initial="calculated" description="Unified slip of wheel 1: (r w - v)/max(|r w|, |v|, v_eps)">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- 50 --> <ScalarVariable name="wheel[2].slip" valueReference="49" causality="output" variability="continuous" initial="calculated" description="Unified slip of wheel 2: (r w - v)/max(|r w|, |v|, v_eps)">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- 51 --> <ScalarVariable name="wheel[3].slip" valueReference="50" causality="output" variability="continuous" initial="calculated" description="Unified slip of wheel 3: (r w - v)/max(|r w|, |v|, v_eps)">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- 52 --> <ScalarVariable name="wheel[1].F" valueReference="51" causality="output" variability="continuous" initial="calculated" description="Drive-direction contact force on the robot at wheel 1">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 53 --> <ScalarVariable name="wheel[2].F" valueReference="52" causality="output" variability="continuous" initial="calculated" description="Drive-direction contact force on the robot at wheel 2">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 54 --> <ScalarVariable name="wheel[3].F" valueReference="53" causality="output" variability="continuous" initial="calculated" description="Drive-direction contact force on the robot at wheel 3">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 55 --> <ScalarVariable name="wheel[1].N" valueReference="54" causality="output" variability="continuous" initial="calculated" description="Normal load on wheel 1">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 56 --> <ScalarVariable name="wheel[2].N" valueReference="55" causality="output" variability="continuous" initial="calculated" description="Normal load on wheel 2">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 57 --> <ScalarVariable name="wheel[3].N" valueReference="56" causality="output" variability="continuous" initial="calculated" description="Normal load on wheel 3">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 58 --> <ScalarVariable name="acc.f[1]" valueReference="57" causality="output" variability="continuous" initial="calculated" description="Ideal specific force at the accelerometer, sensor axis 1, gravity included">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 59 --> <ScalarVariable name="acc.f[2]" valueReference="58" causality="output" variability="continuous" initial="calculated" description="Ideal specific force at the accelerometer, sensor axis 2, gravity included">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 60 --> <ScalarVariable name="acc.f[3]" valueReference="59" causality="output" variability="continuous" initial="calculated" description="Ideal specific force at the accelerometer, sensor axis 3, gravity included">
      <Real unit="m/s2"/>
    </ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="34" dependencies=""/>
      <Unknown index="35" dependencies=""/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="37" dependencies=""/>
      <Unknown index="38" dependencies=""/>
      <Unknown index="39" dependencies=""/>
      <Unknown index="40" dependencies="28 29 30 31 32" dependenciesKind="fixed fixed fixed fixed fixed"/>
      <Unknown index="41" dependencies="28 29 30 31 32" dependenciesKind="fixed fixed fixed fixed fixed"/>
      <Unknown index="42" dependencies="28 29 30 33" dependenciesKind="fixed fixed fixed fixed"/>
      <Unknown index="43" dependencies=""/>
      <Unknown index="44" dependencies=""/>
      <Unknown index="45" dependencies=""/>
      <Unknown index="46" dependencies=""/>
      <Unknown index="47" dependencies=""/>
      <Unknown index="48" dependencies=""/>
      <Unknown index="49" dependencies=""/>
      <Unknown index="50" dependencies=""/>
      <Unknown index="51" dependencies=""/>
      <Unknown index="52" dependencies="28 29 30" dependenciesKind="fixed fixed fixed"/>
      <Unknown index="53" dependencies="28 29 30" dependenciesKind="fixed fixed fixed"/>
      <Unknown index="54" dependencies="28 29 30" dependenciesKind="fixed fixed fixed"/>
      <Unknown index="55" dependencies="28 29 30" dependenciesKind="fixed fixed fixed"/>
      <Unknown index="56" dependencies="28 29 30" dependenciesKind="fixed fixed fixed"/>
      <Unknown index="57" dependencies="28 29 30" dependenciesKind="fixed fixed fixed"/>
      <Unknown index="58" dependencies="28 29 30 31 32 33" dependenciesKind="fixed fixed fixed fixed fixed fixed"/>
      <Unknown index="59" dependencies="28 29 30 31 32 33" dependenciesKind="fixed fixed fixed fixed fixed fixed"/>
      <Unknown index="60" dependencies="28 29 30 31 32 33" dependenciesKind="fixed fixed fixed fixed fixed fixed"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="34"/>
      <Unknown index="35"/>
      <Unknown index="36"/>
      <Unknown index="37"/>
      <Unknown index="38"/>
      <Unknown index="39"/>
      <Unknown index="40"/>
      <Unknown index="41"/>
      <Unknown index="42"/>
      <Unknown index="43"/>
      <Unknown index="44"/>
      <Unknown index="45"/>
      <Unknown index="46"/>
      <Unknown index="47"/>
      <Unknown index="48"/>
      <Unknown index="49"/>
      <Unknown index="50"/>
      <Unknown index="51"/>
      <Unknown index="52"/>
      <Unknown index="53"/>
      <Unknown index="54"/>
      <Unknown index="55"/>
      <Unknown index="56"/>
      <Unknown index="57"/>
      <Unknown index="58"/>
      <Unknown index="59"/>
      <Unknown index="60"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
