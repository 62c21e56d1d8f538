"""A real TurtlePlant FMU that misbehaves on request, for the tests of issue 21: the project's own
C sources compiled here with gcc, with fmi2DoStep and fmi2GetReal wrapped (objcopy renames the
real ones). What it does comes from the environment, so that one build serves every case (and
reaches a `cosim` subprocess and the FMU process of --isolate-fmus):

    COSIM_TEST_MISBEHAVE=MODE@T    from simulated time T (s) on:
        hang     fmi2DoStep never returns          segv     fmi2DoStep dereferences NULL
        abort    fmi2DoStep calls abort()           exit     fmi2DoStep calls exit(3)
        nan / inf / huge    fmi2GetReal returns NaN / +inf / 1e300 for the output x
        ghang    fmi2GetReal never returns
    COSIM_TEST_MARKER=PATH         created when fmi2DoStep starts to misbehave
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

WRAPPER = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "fmi2Functions.h"

fmi2Status real_fmi2DoStep(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
fmi2Status real_fmi2GetReal(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);

static char mode[16];
static double at = 1e300, now = 0.0;

static void setup(void) {
    static int done;
    if (done) return;
    done = 1;
    const char *s = getenv("COSIM_TEST_MISBEHAVE");
    const char *a = s ? strchr(s, '@') : NULL;
    if (!a || a - s >= (long)sizeof mode) return;
    memcpy(mode, s, a - s);
    at = atof(a + 1);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean nsp) {
    setup();
    if (t >= at - 1e-9) {
        const char *marker = getenv("COSIM_TEST_MARKER");   /* tells the test the hang has begun */
        if (marker) fclose(fopen(marker, "w"));
        if (!strcmp(mode, "hang")) for (;;) usleep(1000);
        if (!strcmp(mode, "segv")) *(volatile int *)0 = 1;
        if (!strcmp(mode, "abort")) abort();
        if (!strcmp(mode, "exit")) exit(3);
    }
    now = t + h;
    return real_fmi2DoStep(c, t, h, nsp);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    setup();
    fmi2Status s = real_fmi2GetReal(c, vr, n, v);
    if (now >= at - 1e-9 && n > 0 && vr[0] == X_VR) {
        if (!strcmp(mode, "nan")) v[0] = NAN;
        if (!strcmp(mode, "inf")) v[0] = INFINITY;
        if (!strcmp(mode, "huge")) v[0] = 1e300;
        if (!strcmp(mode, "ghang")) for (;;) usleep(1000);
    }
    return s;
}
"""


def build(folder: Path) -> Path:
    """folder/TurtlePlant.fmu: the built plant FMU with the misbehaving binary in it."""
    import fmpy
    from fmpy import read_model_description

    from cosim.fmu.build import FMUS_DIR, fmu_path

    src = fmu_path("TurtlePlant")
    folder.mkdir(parents=True, exist_ok=True)
    headers = Path(fmpy.__file__).parent / "c-code"
    x_vr = next(v.valueReference for v in read_model_description(str(src)).modelVariables if v.name == "x")
    inc = ["-I", str(headers), "-I", str(FMUS_DIR / "framework"), "-I", str(FMUS_DIR / "TurtlePlant")]
    objs = []
    for c in (FMUS_DIR / "framework" / "fmu_framework.c", FMUS_DIR / "TurtlePlant" / "model.c"):
        o = folder / (c.stem + ".o")
        subprocess.run(["gcc", "-c", "-O1", "-fPIC", *inc, str(c), "-o", str(o)], check=True)
        subprocess.run(["objcopy", "--redefine-sym", "fmi2DoStep=real_fmi2DoStep",
                        "--redefine-sym", "fmi2GetReal=real_fmi2GetReal", str(o)], check=True)
        objs.append(str(o))
    (folder / "wrapper.c").write_text(WRAPPER)
    so = folder / "TurtlePlant.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", f"-DX_VR={x_vr}", *inc, str(folder / "wrapper.c"),
                    *objs, "-o", str(so), "-lm"], check=True)
    out = folder / "TurtlePlant.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = so.read_bytes() if item.filename.endswith("binaries/linux64/TurtlePlant.so") else zin.read(item)
            zout.writestr(item, data)
    return out


def available() -> bool:
    return bool(shutil.which("gcc") and shutil.which("objcopy"))
