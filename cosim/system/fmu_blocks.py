"""The FMUs as blocks: the TurtlePlant and the three DCMotors (through cosim.fmu), stepped in the
communication phase of a tick, Gauss-Seidel: the motors first (voltage, wheel speed at t_k), then the
plant with the motors' torques, both to t_k+1.

The FMU-to-FMU part of the system is `CONNECTIONS`, the same table the SSP export writes
(cosim/fmu/ssp.py); the exchange between the FMUs is derived from it (`FmuNetwork`).
"""

from __future__ import annotations

import math
from pathlib import Path

from cosim.fmu.instance import OUTPUT_LIMIT
from cosim.system.block import Block, Port

_hypot = math.hypot

PLANT_OUTPUTS = (
    ["x", "y", "phi", "vx", "vy", "phidot", "ax", "ay", "phiddot"]
    + [f"wheel[{i}].{v}" for v in ("angle", "w", "slip", "F", "N") for i in (1, 2, 3)]
    + ["acc.f[1]", "acc.f[2]", "acc.f[3]"]
)
PLANT_INPUTS = ([f"wheel[{i}].tau" for i in (1, 2, 3)] + [f"wheel[{i}].mu_scale" for i in (1, 2, 3)]
                + ["F_ext[1]", "F_ext[2]", "M_ext"])
MOTOR_INPUTS = ["U_cmd", "w_wheel"]
MOTOR_OUTPUTS = ["tau_wheel", "i", "w_motor", "P_elec"]

#: The declared connections between FMUs (source instance, output) -> (target instance, input).
CONNECTIONS = (
    [((f"motor{i}", "tau_wheel"), ("plant", f"wheel[{i}].tau")) for i in (1, 2, 3)]
    + [(("plant", f"wheel[{i}].w"), (f"motor{i}", "w_wheel")) for i in (1, 2, 3)]
)
INSTANCES = ("plant", "motor1", "motor2", "motor3")
MOTOR_NAMES = INSTANCES[1:]
_OUTPUTS = {"plant": PLANT_OUTPUTS, "motor": MOTOR_OUTPUTS}
_INPUTS = {"plant": PLANT_INPUTS, "motor": MOTOR_INPUTS}


#: `--fmu KIND=PATH` / a scenario's [fmus] table: which model each kind of block loads.
KINDS = {"plant": "TurtlePlant", "motor": "DCMotor"}
#: The parameters the Python side reads from each model (allocation, controller design, bound).
_PARAMETERS = {
    "plant": ["m", "J_z", "r_wheel", "R[1]", "R[2]", "R[3]", "J_wheel", "g", "x0", "y0", "phi0"],
    "motor": ["R", "L", "k_t", "J_rotor", "gear_ratio", "gear_efficiency", "U_max", "I_max", "b_visc",
              "tau_coul", "w_coul"],
}


def run_fmus(scenario, defaults: dict[str, Path] | None = None) -> dict[str, Path]:
    """The FMU files of a run: the project's build (or `defaults`), with the scenario's [fmus]
    choices (absolute paths, cosim/config/scenario.py) in place of it, each checked to have the
    variables the blocks use."""
    from cosim.fmu.build import ensure_fmus

    chosen = scenario.section("fmus")
    paths = dict(defaults) if defaults else (ensure_fmus() if set(KINDS) - set(chosen) else {})
    for kind, path in chosen.items():
        paths[KINDS[kind]] = Path(path)
    for kind, model in KINDS.items():
        check_interface(kind, paths[model])
    return paths


def check_interface(kind: str, path: Path) -> None:
    """The FMU at `path` has every variable a `kind` block connects or reads, with the causality and
    type it needs: a missing or differently typed one is one line naming it (before any binary is
    loaded)."""
    from cosim.errors import CosimError
    from cosim.fmu.files import model_info

    variables = model_info(path).variables
    need = ([(n, "input") for n in _INPUTS[kind]] + [(n, "output") for n in _OUTPUTS[kind]]
            + [(n, "parameter") for n in _PARAMETERS[kind]])
    for name, causality in need:
        v = variables.get(name)
        what = f"fmus.{kind}: {path}: the {kind} block needs the Real {causality} {name!r}"
        if v is None:
            raise CosimError(f"{what}; the FMU has no such variable")
        if v.type != "Real" or v.causality != causality:
            article = "an" if v.type[0] in "AEIOU" else "a"
            raise CosimError(f"{what}; the FMU's {name!r} is {article} {v.type} {v.causality}")


def connection_indices() -> dict[str, list[tuple[int, str, int]]]:
    """For each target instance: (input index, source instance, output index) per connection, as
    positions in the batched input/output vectors. Raises if a connection names an unknown variable."""
    table: dict[str, list[tuple[int, str, int]]] = {name: [] for name in INSTANCES}
    for (src, out), (dst, inp) in CONNECTIONS:
        kind_src, kind_dst = src.rstrip("123"), dst.rstrip("123")
        table[dst].append((_INPUTS[kind_dst].index(inp), src, _OUTPUTS[kind_src].index(out)))
    return table


class FmuNetwork:
    """The four FMU instances and the exchange between them along `CONNECTIONS`."""

    def __init__(self, fmu_paths: dict[str, Path], plant_params: dict, motor_params: dict):
        self.fmu_paths, self.plant_params, self.motor_params = fmu_paths, plant_params, motor_params
        self.plant, self.motors = None, []
        self.plant_in = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]  # torques, mu_scale, F_ext, M_ext
        self.motor_in = [[0.0, 0.0] for _ in range(3)]
        self.plant_out: list[float] = []
        self.motor_out: list = [None, None, None]
        self.conn = connection_indices()
        #: --isolate-fmus: the FMUs run in a process of their own (cosim/fmu/isolated.py)
        self.isolate = False
        self.host = None
        self._sources = {target: [(j, -1 if src == "plant" else int(src[-1]) - 1, k) for j, src, k in conns]
                         for target, conns in self.conn.items()}
        #: step the FMUs through one compiled call per block (cosim.fmu.compiled) where numba compiles;
        #: False (set before `instantiate`): through FmuInstance.step_with, the Python reference
        self.use_compiled = True
        self.motor_group = self.plant_group = None

    def instantiate(self) -> None:
        """Instantiate the four FMUs (on failure, those made are freed) and resolve the variables."""
        from functools import partial

        from cosim.fmu import FmuInstance

        make = FmuInstance
        if self.isolate:
            from cosim.fmu.isolated import FmuHost, IsolatedFmu

            self.host = FmuHost()
            make = partial(IsolatedFmu, self.host)
        try:
            self.plant = make(self.fmu_paths["TurtlePlant"], "plant", self.plant_params)
            for i in (1, 2, 3):
                self.motors.append(make(self.fmu_paths["DCMotor"], f"motor{i}", self.motor_params))
        except BaseException:
            self.free()
            raise
        self.vr_plant_out = self.plant.vrs(PLANT_OUTPUTS)
        self.vr_plant_in = self.plant.vrs(PLANT_INPUTS)
        self.vr_motor_in = [m.vrs(MOTOR_INPUTS) for m in self.motors]
        self.vr_motor_out = [m.vrs(MOTOR_OUTPUTS) for m in self.motors]
        from cosim.fmu import compiled

        # (isolated FMUs live in another process: no function addresses to call here)
        if self.use_compiled and not self.isolate and compiled.available():
            self._compile_groups(compiled)

    def _compile_groups(self, compiled) -> None:
        """The motors' and the plant's steps as two compiled calls over one `io` array: the plant's
        outputs (read into io by `read_plant`), each motor's inputs and outputs, the plant's inputs;
        the exchange along `CONNECTIONS` as links between the slots (cosim.fmu.compiled)."""
        n_p, n_pi, n_mi, n_mo = len(PLANT_OUTPUTS), len(PLANT_INPUTS), len(MOTOR_INPUTS), len(MOTOR_OUTPUTS)
        p_out = 0
        m_in = [n_p + i * (n_mi + n_mo) for i in range(3)]
        m_out = [a + n_mi for a in m_in]
        p_in = n_p + 3 * (n_mi + n_mo)
        size = p_in + n_pi
        out_slot = {"plant": p_out, **{name: m_out[i] for i, name in enumerate(MOTOR_NAMES)}}
        in_slot = {"plant": p_in, **{name: m_in[i] for i, name in enumerate(MOTOR_NAMES)}}
        links = [(in_slot[dst] + j, out_slot[src] + k) for dst, conns in self.conn.items() for j, src, k in conns]
        self.motor_group = compiled.StepGroup(self.motors, self.vr_motor_in, self.vr_motor_out, m_in, m_out, size,
                                              [ln for ln in links if ln[0] < p_in])
        io = self.motor_group.io
        self.plant_group = compiled.StepGroup([self.plant], [self.vr_plant_in], [None], [p_in], [0], size,
                                              [ln for ln in links if ln[0] >= p_in])
        self.plant_group.io = io   # one io for both groups (the plant's links read the motors' outputs)
        self.io, self._m_in, self._m_out, self._p_in = io, m_in, m_out, p_in
        import ctypes

        self._plant_out_c = (ctypes.c_double * n_p).from_address(io.ctypes.data + 8 * p_out)

    def read_plant(self) -> list[float]:
        """The plant's outputs now (one fmi2GetReal), also into the compiled groups' io."""
        if self.motor_group is None:
            self.plant_out = self.plant.get(self.vr_plant_out)
            return self.plant_out
        self.plant_out = out = self.plant.get_into(self.vr_plant_out, self._plant_out_c)
        return out

    def initialize(self) -> None:
        """Start values propagated through the connections before the first step (plant outputs ->
        motor inputs, then motor outputs -> plant inputs), in initialization mode."""
        for f in self.instances():
            f.enter_initialization()
        self.plant.set(self.vr_plant_in, self.plant_in)
        self.plant_out = self.plant.get(self.vr_plant_out)
        for i, m in enumerate(self.motors):
            self.exchange(f"motor{i + 1}", self.motor_in[i])
            m.set(self.vr_motor_in[i], self.motor_in[i])
            self.motor_out[i] = m.get(self.vr_motor_out[i])
        self.exchange("plant", self.plant_in)
        self.plant.set(self.vr_plant_in, self.plant_in)
        for f in self.instances():
            f.exit_initialization()

    def instances(self) -> list:
        return [f for f in (self.plant, *self.motors) if f is not None]

    def exchange(self, target: str, inputs: list[float]) -> None:
        """Fill `inputs` of `target` from its sources' latest outputs, per the connection list."""
        plant_out, motor_out = self.plant_out, self.motor_out
        for j, m, k in self._sources[target]:   # m: -1 for the plant, else the motor's index
            inputs[j] = (plant_out if m < 0 else motor_out[m])[k]

    def free(self) -> None:
        for f in self.instances():
            try:
                f.free()
            except Exception:  # noqa: BLE001 - freeing after an FMU error must not hide the error
                pass
        if self.host is not None:
            self.host.close()


class Motors(Block):
    """The three DCMotor FMUs (one per wheel), stepped t_k -> t_k+1 with this tick's voltages."""

    inputs = (Port("U", "V", "motor voltage commands, wheels 1..3"),)
    outputs = (Port("tau_wheel", "N*m", "torque at the wheel axle"), Port("i", "A", "armature current"),
               Port("w_motor", "rad/s", "motor shaft speed"), Port("P_elec", "W", "electrical power"),
               Port("U_cmd", "V", "voltage held over the step that ended at this tick"))
    topics = {"/motors": {}}

    @classmethod
    def from_context(cls, ctx) -> "Motors":
        return cls(ctx.fmu_network(), ctx.dt)

    def __init__(self, network: FmuNetwork, dt: float):
        self.net, self.dt = network, dt
        self.U_cmd = [0.0, 0.0, 0.0]

    def step(self, t_ns: int, U) -> None:
        net, t, dt = self.net, t_ns * 1e-9, self.dt
        out = net.motor_out
        group = net.motor_group
        if group is not None:   # one compiled call: each motor's set, doStep, get (cosim.fmu.compiled)
            io, m_in, m_out = net.io, net._m_in, net._m_out
            io[m_in[0]], io[m_in[1]], io[m_in[2]] = U
            try:
                group.step(t, dt)
            finally:
                values = io.tolist()
                out[0], out[1], out[2] = (values[a:a + 4] for a in m_out)
            if not _hypot(*out[0], *out[1], *out[2]) < OUTPUT_LIMIT:   # each output checked, as `get` does
                for i, m in enumerate(net.motors):
                    m._check_outputs(net.vr_motor_out[i], out[i])
            self.U_cmd = U
            return
        for i, m in enumerate(net.motors):
            u = net.motor_in[i]
            u[0] = U[i]
            net.exchange(MOTOR_NAMES[i], u)
            out[i] = m.step_with(net.vr_motor_in[i], u, t, dt, net.vr_motor_out[i])   # set, doStep, get
        self.U_cmd = U

    tau_wheel = property(lambda self: [m[0] for m in self.net.motor_out])
    i = property(lambda self: [m[1] for m in self.net.motor_out])
    w_motor = property(lambda self: [m[2] for m in self.net.motor_out])
    P_elec = property(lambda self: [m[3] for m in self.net.motor_out])


class Plant(Block):
    """The TurtlePlant FMU: rigid body, three omniwheels with tyre slip, the accelerometer's specific
    force. Its outputs are those at the start of the tick (t_k); `step` takes it to t_k+1."""

    inputs = (Port("mu_scale", "", "surface friction factor under each wheel"),
              Port("force", "N | N*m", "external force Fx, Fy (global) and moment M"))
    outputs = (Port("out", "", "every output of the plant, in PLANT_OUTPUTS order"),
               *(Port(n, "SI", f"{n} of the rigid body, global") for n in PLANT_OUTPUTS[:9]),
               Port("angle", "rad", "wheel angles"), Port("w", "rad/s", "wheel speeds"),
               Port("slip", "", "unified slip"), Port("F", "N", "drive-direction contact forces"),
               Port("N", "N", "normal loads"), Port("acc_f", "m/s^2", "accelerometer specific force"),
               Port("rim_speed", "m/s", "rim speeds r_wheel w"))
    topics = {
        "/plant/truth": {},
        "/plant/wheels": {"mu_scale": "inputs:mu_scale"},
    }

    @classmethod
    def from_context(cls, ctx) -> "Plant":
        return cls(ctx.fmu_network(), ctx.dt, ctx.r_wheel)

    def __init__(self, network: FmuNetwork, dt: float, r_wheel: float):
        self.net, self.dt, self.r_wheel = network, dt, r_wheel

    def read(self) -> None:
        """The plant's outputs at the start of the tick."""
        out = self.out = self.net.read_plant()
        (self.x, self.y, self.phi, self.vx, self.vy, self.phidot, self.ax, self.ay, self.phiddot) = out[0:9]
        self.angle, self.w, self.slip, self.F, self.N, self.acc_f = (
            out[9:12], out[12:15], out[15:18], out[18:21], out[21:24], out[24:27])
        self._c, self._s = math.cos(self.phi), math.sin(self.phi)

    def step(self, t_ns: int, mu_scale, force) -> None:
        net = self.net
        p_in = net.plant_in
        p_in[3:6] = mu_scale   # manipulated inputs
        p_in[6:9] = force
        if net.plant_group is not None:   # one compiled call: the torques linked, set, doStep
            a = net._p_in
            net.io[a + 3:a + 9] = p_in[3:9]
            net.plant_group.step(t_ns * 1e-9, self.dt)
            return
        net.exchange("plant", p_in)
        net.plant.step_with(net.vr_plant_in, p_in, t_ns * 1e-9, self.dt)   # set, doStep

    # the local-frame views of /plant/truth (Rot(phi)^T): the rotation once a tick, in read()
    vx_local = property(lambda self: self._c * self.vx + self._s * self.vy)
    vy_local = property(lambda self: -self._s * self.vx + self._c * self.vy)
    ax_local = property(lambda self: self._c * self.ax + self._s * self.ay)
    ay_local = property(lambda self: -self._s * self.ax + self._c * self.ay)
    rim_speed = property(lambda self: [wi * self.r_wheel for wi in self.w])
