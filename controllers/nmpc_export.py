"""The NMPC's per-sample computation as C: exported sources, their compilation, and the compiled library in the
loop (``controller.backend = c``).

:func:`export_nmpc` writes, for one NMPC (its prediction model, horizon, weights and limits as constants):

- ``nmpc_generated.c``/``.h``: the real-time iteration by CasADi's code generation
  (:func:`controllers.rti_codegen.iteration_function`: the rollout, the condensing, the QP's data and the DAQP
  solve) and the EKF's predict–correct step, without and with an MWD sample
  (:func:`controllers.rti_codegen.ekf_function`);
- ``nmpc.c``/``nmpc.h``: the sample around them, written out here — the estimator (the EKF; or the true
  state: the model state solved from the outputs, or the model driven by the measured bit friction), up to
  ``rti_iterations`` iterations with the tolerance test (and, with ``rti_globalization = trust-region``, each
  step judged by the NLP's objective, :func:`controllers.rti_codegen.merit_function`, as
  :meth:`controllers.rti.RealTimeIteration.step` judges it), the shift and warm start of the plan (or, with
  ``rti_start = held``, every sample's start from the last command held), the recovery of
  a failed sample (the next move of the last good plan, else the host's fallback command, else hold) and the
  torque and rate limits — the logic of :class:`controllers.nmpc.Nmpc` with the RTI scheme;
- ``include/daqp/`` and ``lib/libdaqpstat.a``: DAQP's headers and static library (MIT licence), copied from
  the CasADi wheel, so that ``make`` needs nothing but a C compiler and builds ``libnmpc.so``, which depends
  on libc and libm only;
- ``Makefile`` and ``nmpc.json`` (the settings and sizes).

The C API (``nmpc.h``)::

    nmpc_t* nmpc_create(void);  void nmpc_reset(nmpc_t*);  void nmpc_free(nmpc_t*);
    int nmpc_step(nmpc_t*, const double y[5], double r, int finite, double fallback, double out[7]);

``y``: with the true-state estimator ω_td [rad/s], ω_bit [rad/s], twist [rad], current [A], T_f [N·m] (NaN
where the model has no such output); with the EKF ω_td [rad/s], surface torque [N·m], current [A], the MWD
bit speed [rad/s] and 1 if it is a new sample (else 0); ``r`` the reference [rad/s]; ``finite`` whether this sample's measurements are usable; ``fallback`` the
fallback controller's command [N·m] (NaN: none). ``out``: the command [N·m], 1 if the iteration succeeded,
the iterations taken, the rollout nodes whose friction solve did not converge, the command's source (0 the
NMPC, 1 the shifted plan, 2 the fallback, 3 hold), the estimated bit speed [rad/s] and bit-torque disturbance
[N·m] (EKF; else 0). Returns 0.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np

from controllers.estimators import ExtendedKalman
from controllers.nmpc import NMPC_DEFAULTS
from controllers.rti import TRUST_ACCEPT, TRUST_FLOOR, TRUST_SHRINK, TRUST_WIDEN
from controllers.rti_codegen import CODEGEN_QP_SOLVERS, NEWTON_STEPS, ekf_function, iteration_function, merit_function
from plants.validation import ConfigError

__all__ = ["export_nmpc", "compile_export", "CompiledNmpc", "compiled_nmpc", "TRUTH", "SOURCES", "BACKENDS",
           "exportable", "compiler", "require_tools", "MEASURED"]

#: The NMPC's backends (``controller.backend``): python (numba kernels and CasADi's QP interface), casadi (the
#: exported iteration as one CasADi Function, evaluated by CasADi's virtual machine: what the C is generated
#: from) or c (this module's compiled library).
BACKENDS = ("python", "casadi", "c")
#: The signals ``nmpc_step`` takes with the true-state estimator, in order: the simulator's noise-free outputs.
TRUTH = ("omega_td", "omega_bit", "twist", "current", "torque_friction")
#: The signals ``nmpc_step`` takes with the EKF, in order: what a rig measures (``mwd_new``: 1 when the MWD bit
#: speed is a sample not fused before, else 0).
MEASURED = ("omega_td", "torque_surface", "current", "omega_bit_mwd", "mwd_new")
#: ``out[4]`` of ``nmpc_step``: where the command came from.
SOURCES = ("nmpc", "shifted plan", "fallback", "hold")
_MATCH = ("omega_td", "omega_bit", "twist", "current")


def exportable(settings: dict, whole_sample: bool = True) -> str | None:
    """Why an NMPC with ``settings`` cannot be exported to C (None if it can); ``whole_sample`` False: only its
    iteration (backend casadi), which leaves the estimator and the deadline to Python."""
    if settings["scheme"] != "rti":
        return f"controller.scheme = {settings['scheme']!r}: only the real-time iteration (rti) is exported"
    if settings["qp_solver"] not in CODEGEN_QP_SOLVERS:
        return (f"controller.qp_solver = {settings['qp_solver']!r}: the export builds on "
                f"{', '.join(CODEGEN_QP_SOLVERS)} (its C interface and static library come with CasADi); expected "
                f"controller.qp_solver = {CODEGEN_QP_SOLVERS[0]}")
    if not whole_sample:
        return None
    if settings["deadline"] not in (None, "none"):
        return "controller.deadline: the deadline is the workbench's emulation; the exported code has none"
    return None


def compiler() -> str | None:
    """The C compiler ``make`` would use (``$CC``, else ``cc``) if it is on PATH, else None."""
    return shutil.which(os.environ.get("CC", "cc"))


def _array(name: str, values, fmt: str = "%.17g") -> str:
    flat = np.asarray(values, dtype=float).ravel()
    return f"static const double {name}[{max(1, flat.size)}] = {{" + ", ".join(fmt % v for v in flat) + ("" if flat.size else "0") + "};"


def _driver(nmpc) -> tuple[str, str]:
    """(nmpc.h, nmpc.c) for ``nmpc``."""
    m, s, rti = nmpc.model, nmpc.settings, nmpc.rti
    n, rows = rti.n, len(rti.lam_a)
    names = [x for x in _MATCH if x in m.outputs]
    rows_matrix = np.array([m.outputs[x][0] for x in names])
    exact = bool(np.linalg.matrix_rank(rows_matrix) == m.nx)
    header = f"""/* The NMPC's per-sample computation, exported by `workbench export-nmpc` (controllers/nmpc_export.py). */
#ifndef NMPC_H
#define NMPC_H
#ifdef __cplusplus
extern "C" {{
#endif
#define NMPC_NX {m.nx}
#define NMPC_N {n}
#define NMPC_ROWS {rows}
#define NMPC_Y 5     /* {"omega_td [rad/s], omega_bit [rad/s], twist [rad], current [A], torque_friction [N m]" if nmpc.settings["estimator"] == "true" else "omega_td [rad/s], torque_surface [N m], current [A], omega_bit_mwd [rad/s], mwd_new (0/1)"} */
#define NMPC_OUT 7   /* command [N m], ok, iterations, unconverged nodes, source (0 nmpc, 1 plan, 2 fallback, 3 hold),
                        the estimated bit speed [rad/s], the estimated bit-torque disturbance [N m] (EKF) */
#define NMPC_DT {s['dt']!r}  /* sample period [s] */
typedef struct nmpc nmpc_t;
nmpc_t* nmpc_create(void);
void nmpc_reset(nmpc_t* s);
void nmpc_free(nmpc_t* s);
int nmpc_step(nmpc_t* s, const double* y, double r, int finite, double fallback, double* out);
#ifdef __cplusplus
}}
#endif
#endif
"""
    channels = [TRUTH.index(x) for x in names]
    pinv = np.linalg.pinv(rows_matrix) if exact else np.zeros((m.nx, max(1, len(names))))
    ekf = s["estimator"] == "ekf"
    ekf_channels = len(nmpc.estimator.channels) if ekf else 2
    body = f"""/* The NMPC's sample around the generated real-time iteration (nmpc_generated.c); see nmpc.h. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "nmpc.h"
#include "nmpc_generated.h"

#define NX NMPC_NX
#define N NMPC_N
#define ROWS NMPC_ROWS
#define TRUST_REGION {int(rti.trust_region)}  /* rti_globalization = trust-region: steps judged by nmpc_rti_merit */
#define HELD_START {int(rti.held_start)}  /* rti_start = held: every sample from the last command held, no warm start */
static const double TRUST_ACCEPT = {TRUST_ACCEPT!r}, TRUST_WIDEN = {TRUST_WIDEN!r}, TRUST_SHRINK = {TRUST_SHRINK!r},
  TRUST_FLOOR = {TRUST_FLOOR!r};
static const int ITERATIONS = {int(s['rti_iterations'])};
static const double TOLERANCE = {rti.tolerance!r};   /* rti_tolerance * T_n [N m] */
static const double RATE = {float(s['torque_rate_limit'] * s['dt'])!r};  /* torque change per sample [N m] */
static const double TORQUE_MIN = {float(s['torque_min'])!r}, TORQUE_MAX = {float(s['torque_max'])!r};
static const int EKF = {int(ekf)};   /* the extended Kalman filter (nmpc_ekf*), else the true state: */
static const int EKF_CHANNELS = {ekf_channels};  /* omega_td, torque_surface[, current] */
static const int EXACT = {int(exact)};   /* the state solved from the outputs, else the model driven by T_f */
static const int NCHANNELS = {len(names)};
static const int CHANNEL[{max(1, len(names))}] = {{{", ".join(map(str, channels)) or "0"}}};
{_array("PINV", pinv)}
{_array("PHI", m.phi)}
{_array("GAMMA_TORQUE", m.gamma_torque)}
{_array("GAMMA_START", m.gamma_start)}
{_array("GAMMA_END", m.gamma_end)}
{_array("BIT_ROW", m.outputs["omega_bit"][0])}
{_array("Q", nmpc.estimator.Q if ekf else np.zeros((m.nx + 1, m.nx + 1)))}
static const double BIT_FEED = {float(m.outputs["omega_bit"][1])!r};

#define NE (NX + 1)
struct nmpc {{
  double x[NX], last_friction, applied;
  int has_last;
  double ez[NE], eP[NE * NE], ez_next[NE], eP_next[NE * NE], ez_pred[NE], eP_pred[NE * NE], edone;
  int started;
  double rti_plan[N], z0[N], lam_x0[N], lam_a0[ROWS];
  int has_rti_plan;
  double plan[N];
  int has_plan, plan_index;
  double z[N], lam_x[N], lam_a[ROWS], iterate[N], change, ok, unconverged, predicted;
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* w;
}};

typedef int (*work_size)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);

static void fit(casadi_int* sizes, work_size work) {{
  /* sizes (arg, res, iw, w) at least those a generated function needs: one work area serves them all */
  casadi_int k, more[4];
  work(more, more + 1, more + 2, more + 3);
  for (k = 0; k < 4; ++k) {{
    if (more[k] > sizes[k]) sizes[k] = more[k];
  }}
}}

nmpc_t* nmpc_create(void) {{
  casadi_int sizes[4] = {{9, 8, 1, 1}};  /* the iteration's 9 arguments and 8 results at least */
  nmpc_t* s = (nmpc_t*)calloc(1, sizeof(nmpc_t));
  if (!s) return 0;
  fit(sizes, nmpc_rti_iteration_work);
  fit(sizes, nmpc_ekf_work);
  fit(sizes, nmpc_ekf_mwd_work);
#if TRUST_REGION
  fit(sizes, nmpc_rti_merit_work);
#endif
  s->arg = (const casadi_real**)calloc(sizes[0], sizeof(casadi_real*));
  s->res = (casadi_real**)calloc(sizes[1], sizeof(casadi_real*));
  s->iw = (casadi_int*)calloc(sizes[2], sizeof(casadi_int));
  s->w = (casadi_real*)calloc(sizes[3], sizeof(casadi_real));
  if (!s->arg || !s->res || !s->iw || !s->w) {{ nmpc_free(s); return 0; }}
  nmpc_rti_iteration_incref(); nmpc_ekf_incref(); nmpc_ekf_mwd_incref();
#if TRUST_REGION
  nmpc_rti_merit_incref();
#endif
  nmpc_reset(s);
  return s;
}}

void nmpc_free(nmpc_t* s) {{
  if (!s) return;
  free(s->arg); free(s->res); free(s->iw); free(s->w); free(s);
}}

void nmpc_reset(nmpc_t* s) {{
  memset(s->x, 0, sizeof(s->x));
  s->has_last = 0; s->last_friction = 0.0; s->applied = 0.0;
  memset(s->ez, 0, sizeof(s->ez)); memcpy(s->eP, Q, sizeof(s->eP)); s->started = 0;
  s->has_rti_plan = 0; s->has_plan = 0; s->plan_index = 0;
  memset(s->z0, 0, sizeof(s->z0)); memset(s->lam_x0, 0, sizeof(s->lam_x0)); memset(s->lam_a0, 0, sizeof(s->lam_a0));
}}

static int estimate_ekf(nmpc_t* s, const double* y, double torque) {{
  /* predict with the torque applied over the last interval, then correct with the measurements */
  double vec[4], started = s->started, trace = 0.0;
  int i, k = 0, measured = 1, use_mwd = y[4] > 0.5, mem, flag;
  vec[k++] = y[0]; vec[k++] = y[1];
  if (EKF_CHANNELS == 3) vec[k++] = y[2];
  if (use_mwd) vec[k++] = y[3];
  s->arg[0] = s->ez; s->arg[1] = s->eP; s->arg[2] = vec; s->arg[3] = &torque; s->arg[4] = &started;
  s->res[0] = s->ez_next; s->res[1] = s->eP_next; s->res[2] = s->ez_pred; s->res[3] = s->eP_pred; s->res[4] = &s->edone;
  if (use_mwd) {{
    mem = nmpc_ekf_mwd_checkout(); flag = nmpc_ekf_mwd(s->arg, s->res, s->iw, s->w, mem); nmpc_ekf_mwd_release(mem);
  }} else {{
    mem = nmpc_ekf_checkout(); flag = nmpc_ekf(s->arg, s->res, s->iw, s->w, mem); nmpc_ekf_release(mem);
  }}
  s->started = 1;
  for (i = 0; i < k; ++i) if (!isfinite(vec[i])) measured = 0;
  if (flag != 0) measured = 0;
  memcpy(s->ez, measured ? s->ez_next : s->ez_pred, sizeof(s->ez));
  memcpy(s->eP, measured ? s->eP_next : s->eP_pred, sizeof(s->eP));
  for (i = 0; i < NE; ++i) {{ trace += s->eP[i * NE + i]; if (!isfinite(s->ez[i])) measured = 0; }}
  if (!isfinite(trace)) measured = 0;
  memcpy(s->x, s->ez, sizeof(s->x));
  return measured;
}}

static int estimate(nmpc_t* s, const double* truth, double torque) {{
  int i, j;
  if (EKF) return estimate_ekf(s, truth, torque);
  if (EXACT) {{  /* x = pinv(C)·y of the outputs that fix the state */
    for (i = 0; i < NX; ++i) {{
      double acc = 0.0;
      for (j = 0; j < NCHANNELS; ++j) acc += PINV[i * NCHANNELS + j] * truth[CHANNEL[j]];
      s->x[i] = acc;
    }}
    return 1;
  }}
  if (s->has_last) {{  /* the interval just ended: T* held, the measured friction at its ends */
    double next[NX];
    for (i = 0; i < NX; ++i) {{
      double acc = 0.0;
      for (j = 0; j < NX; ++j) acc += PHI[i * NX + j] * s->x[j];
      next[i] = acc + GAMMA_TORQUE[i] * torque + GAMMA_START[i] * s->last_friction + GAMMA_END[i] * truth[4];
    }}
    memcpy(s->x, next, sizeof(next));
  }}
  s->last_friction = truth[4];
  s->has_last = 1;
  return 1;
}}

static int iterate(nmpc_t* s, double r, const double* guess, double radius) {{
  double d = EKF ? s->ez[NX] : 0.0, u = s->applied;  /* the estimated bit-torque disturbance [N m] */
  s->arg[0] = s->x; s->arg[1] = &r; s->arg[2] = &u; s->arg[3] = &d; s->arg[4] = guess;
  s->arg[5] = s->z0; s->arg[6] = s->lam_x0; s->arg[7] = s->lam_a0; s->arg[8] = &radius;
  s->res[0] = s->z; s->res[1] = s->lam_x; s->res[2] = s->lam_a; s->res[3] = s->iterate;
  s->res[4] = &s->change; s->res[5] = &s->ok; s->res[6] = &s->unconverged; s->res[7] = &s->predicted;
  int mem = nmpc_rti_iteration_checkout();
  int flag = nmpc_rti_iteration(s->arg, s->res, s->iw, s->w, mem);
  nmpc_rti_iteration_release(mem);
  return flag == 0 && s->ok > 0.5;
}}

static double objective(nmpc_t* s, double r, const double* U) {{
  /* the NLP's objective at the commands U along the nonlinear prediction (trust region only) */
  double value = 0.0;
#if TRUST_REGION
  double d = EKF ? s->ez[NX] : 0.0, u = s->applied;
  s->arg[0] = s->x; s->arg[1] = &r; s->arg[2] = &u; s->arg[3] = &d; s->arg[4] = U;
  s->res[0] = &value;
  int mem = nmpc_rti_merit_checkout();
  int flag = nmpc_rti_merit(s->arg, s->res, s->iw, s->w, mem);
  nmpc_rti_merit_release(mem);
  if (flag != 0) value = INFINITY;  /* not reached: the objective's graph has no solver; a step is then rejected */
#else
  (void)s; (void)r; (void)U;  /* full steps: not called */
#endif
  return value;
}}

static void restore(nmpc_t* s) {{
  /* the last accepted plan's solution and multipliers (its warm start) back, after a rejected step */
  memcpy(s->z, s->z0, sizeof(s->z)); memcpy(s->lam_x, s->lam_x0, sizeof(s->lam_x));
  memcpy(s->lam_a, s->lam_a0, sizeof(s->lam_a));
}}

int nmpc_step(nmpc_t* s, const double* y, double r, int finite, double fallback, double* out) {{
  int i, ok = 0, taken = 0, source = 0;
  double command = 0.0, unconverged = 0.0, guess[N], bit = 0.0;
  if (!estimate(s, y, s->applied)) finite = 0;
  for (i = 0; i < NX; ++i) bit += BIT_ROW[i] * s->x[i];
  out[5] = bit + BIT_FEED * s->applied;
  out[6] = EKF ? s->ez[NX] : 0.0;
  for (i = 0; i < NX; ++i) if (!isfinite(s->x[i])) finite = 0;
  if (finite) {{
    double radius = INFINITY, merit, trial;
    if (HELD_START) {{
      s->has_rti_plan = 0;
      memset(s->z0, 0, sizeof(s->z0)); memset(s->lam_x0, 0, sizeof(s->lam_x0)); memset(s->lam_a0, 0, sizeof(s->lam_a0));
    }}
    for (i = 0; i < N; ++i) guess[i] = s->has_rti_plan ? s->rti_plan[i] : s->applied;
    merit = TRUST_REGION ? objective(s, r, guess) : 0.0;
    while (taken < ITERATIONS) {{
      ok = iterate(s, r, guess, radius);
      taken += 1;
      unconverged += s->unconverged;
      if (!ok && radius < INFINITY) {{ ok = 1; restore(s); break; }}  /* a bounded QP failed: the last plan stands */
      if (!ok) break;
      if (TRUST_REGION && s->change > TOLERANCE) {{
        trial = objective(s, r, s->iterate);
        if (s->predicted > TRUST_FLOOR * fmax(1.0, fabs(merit))) {{  /* else too small to judge: taken whole */
          if (merit - trial < TRUST_ACCEPT * s->predicted) {{  /* rejected: the same QP again, closer to the plan */
            radius = TRUST_SHRINK * s->change;
            restore(s);
            if (radius <= TOLERANCE) break;
            continue;
          }}
          if (merit - trial > TRUST_WIDEN * s->predicted && s->change >= radius * (1.0 - 1e-9)) radius *= 2.0;
        }}
        merit = trial;
      }}
      memcpy(guess, s->iterate, sizeof(guess));
      if (s->change <= TOLERANCE) break;
      memcpy(s->z0, s->z, sizeof(s->z0)); memcpy(s->lam_x0, s->lam_x, sizeof(s->lam_x0));
      memcpy(s->lam_a0, s->lam_a, sizeof(s->lam_a0));
    }}
    if (!ok) {{
      s->has_rti_plan = 0;
      memset(s->z0, 0, sizeof(s->z0)); memset(s->lam_x0, 0, sizeof(s->lam_x0)); memset(s->lam_a0, 0, sizeof(s->lam_a0));
    }} else {{  /* shift the plan and the warm start one interval */
      int b;
      for (i = 0; i < N - 1; ++i) {{ s->rti_plan[i] = guess[i + 1]; s->z0[i] = s->z[i + 1]; s->lam_x0[i] = s->lam_x[i + 1]; }}
      s->rti_plan[N - 1] = guess[N - 1]; s->z0[N - 1] = 0.0; s->lam_x0[N - 1] = 0.0;
      for (b = 0; b < ROWS; b += N) {{
        for (i = 0; i < N - 1; ++i) s->lam_a0[b + i] = s->lam_a[b + i + 1];
        s->lam_a0[b + N - 1] = s->lam_a[b + N - 1];
      }}
      s->has_rti_plan = 1;
      memcpy(s->plan, guess, sizeof(guess));
      s->has_plan = 1; s->plan_index = 1;
      command = guess[0];
    }}
  }}
  if (!ok) {{
    if (s->has_plan && s->plan_index < N) {{ source = 1; command = s->plan[s->plan_index++]; }}
    else if (!isnan(fallback)) {{ source = 2; command = fallback; }}
    else {{ source = 3; command = s->applied; }}
  }}
  command = fmin(fmax(command, s->applied - RATE), s->applied + RATE);
  command = fmin(fmax(command, TORQUE_MIN), TORQUE_MAX);
  s->applied = command;
  out[0] = command; out[1] = ok; out[2] = taken; out[3] = unconverged; out[4] = source;
  return 0;
}}
"""
    return header, body


_MAKEFILE = """# Builds libnmpc.so (the NMPC's sample: nmpc.h) with the system C compiler; nothing else is needed.
# `make example` also builds ./example, a C program that runs the controller for a few samples.
CC ?= cc
CFLAGS ?= -O2
LIBRARY = libnmpc.so

$(LIBRARY): nmpc.c nmpc.h nmpc_generated.c nmpc_generated.h lib/libdaqpstat.a
\t$(CC) $(CFLAGS) -fPIC -shared -Iinclude nmpc.c nmpc_generated.c lib/libdaqpstat.a -lm -o $(LIBRARY)

example: example.c $(LIBRARY)
\t$(CC) $(CFLAGS) example.c -L. -lnmpc -Wl,-rpath,'$$ORIGIN' -lm -o example

clean:
\trm -f $(LIBRARY) example

.PHONY: clean
"""

_EXAMPLE = """/* Runs the exported NMPC for 20 samples with the string at rest (every input zero: at rest, stuck, nothing
   measured), and prints each sample's command [N m], success, iterations and source: a start-up. */
#include <math.h>
#include <stdio.h>
#include "nmpc.h"

int main(void) {
  double y[NMPC_Y] = {0.0, 0.0, 0.0, 0.0, 0.0}, out[NMPC_OUT];
  int k;
  nmpc_t* controller = nmpc_create();
  if (!controller) return 1;
  for (k = 0; k < 20; ++k) {
    nmpc_step(controller, y, %(reference)r, 1, NAN, out);
    printf("%%d %%.17g %%g %%g %%g\\n", k, out[0], out[1], out[2], out[4]);
  }
  nmpc_free(controller);
  return 0;
}
"""


def _ekf_of(nmpc):
    """The NMPC's EKF, or (true-state estimator) one with the default noise levels: the driver calls it only
    with estimator = ekf, but links both."""
    if isinstance(nmpc.estimator, ExtendedKalman):
        return nmpc.estimator
    s = NMPC_DEFAULTS
    return ExtendedKalman(nmpc.model, **{k: s[f"ekf_{k}"] for k in ("sigma_speed", "sigma_torque", "sigma_current",
                                                                 "sigma_mwd", "sigma_bit", "sigma_td", "sigma_disturbance")})


#: The check CasADi's code generation puts after a conic solve: with ``error_on_fail`` false it returns −1, which
#: the calling code takes for a failed evaluation of the whole iteration (``if (flag) return 1;``), where CasADi's
#: virtual machine goes on with the QP's result.
_FAILED_QP_RETURN = re.compile(r"if \(!d_qp\.success\) \{\s*return -1;\s*\}")


def _keep_going_on_failed_qps(source: Path, expected: int) -> None:
    """Remove from the generated ``source`` the early return after each of its ``expected`` QP solves (the QP
    with the moves' bounds alone, the whole QP and, dc-motor, the one with the voltage limit softened;
    :data:`_FAILED_QP_RETURN`), so that the compiled iteration, as the virtual machine does, goes on to its own
    tests of the QP's solution (``ok``) and, where the hard QP failed, to the QP with the voltage limit softened.
    Raises RuntimeError if the generated code does not hold that check ``expected`` times (another CasADi)."""
    marker = "/* a failed QP: judged by the iteration's own test (ok) */"
    text, found = _FAILED_QP_RETURN.subn(marker, source.read_text())
    if found != expected:
        raise RuntimeError(f"export: CasADi {ca.__version__}'s generated code has {found} failed-QP returns where "
                           f"{expected} were expected; the export is written for CasADi 3.8")
    source.write_text(text)


def export_nmpc(nmpc, out, reference: float = 1.0) -> dict:
    """Write the C sources of ``nmpc``'s per-sample computation, DAQP's headers and library, a Makefile and an
    example program (run at the ``reference`` speed [rad/s]) into ``out`` (module docstring); returns the
    manifest written as ``nmpc.json``. Raises ConfigError for an NMPC that cannot be exported."""
    why = exportable(nmpc.settings)
    if why is not None:
        raise ConfigError(f"export: {why}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    generator = ca.CodeGenerator("nmpc_generated.c", {"with_header": True})
    generator.add(iteration_function(nmpc.rti, "nmpc_rti_iteration"))
    if nmpc.rti.trust_region:
        generator.add(merit_function(nmpc.rti, "nmpc_rti_merit"))
    for mwd, name in ((False, "nmpc_ekf"), (True, "nmpc_ekf_mwd")):
        generator.add(ekf_function(nmpc.rti, _ekf_of(nmpc), mwd, name))
    generator.generate(f"{out}{os.sep}")
    _keep_going_on_failed_qps(out / "nmpc_generated.c", 3 if nmpc.rti.soft is not None else 2)
    header, body = _driver(nmpc)
    (out / "nmpc.h").write_text(header)
    (out / "nmpc.c").write_text(body)
    (out / "Makefile").write_text(_MAKEFILE)
    (out / "example.c").write_text(_EXAMPLE % {"reference": float(reference)})
    wheel = Path(ca.__file__).parent
    shutil.copytree(wheel / "include" / "daqp", out / "include" / "daqp", dirs_exist_ok=True)
    (out / "lib").mkdir(exist_ok=True)
    shutil.copyfile(wheel / "libdaqpstat.a", out / "lib" / "libdaqpstat.a")
    settings = {k: v for k, v in nmpc.config().items() if isinstance(v, (int, float, str, bool)) or v is None}
    manifest = {"settings": settings, "states": nmpc.model.nx, "intervals": nmpc.rti.n,
                "rows": len(nmpc.rti.lam_a), "newton_steps": NEWTON_STEPS, "truth": list(TRUTH),
                "casadi": ca.__version__,
                "sources": {p.name: hashlib.sha256(p.read_bytes()).hexdigest()[:16]
                            for p in sorted(out.glob("*.[ch]"))}}
    (out / "nmpc.json").write_text(json.dumps(manifest, indent=1, sort_keys=True))
    return manifest


def require_tools() -> str:
    """The C compiler's path; ConfigError if there is no compiler or no ``make`` on PATH."""
    cc = compiler()
    if cc is None:
        raise ConfigError(f"controller.backend = c: no C compiler {os.environ.get('CC', 'cc')!r} on PATH; expected "
                          "gcc or clang (CC=...), or controller.backend = python")
    if shutil.which("make") is None:
        raise ConfigError("controller.backend = c: no 'make' on PATH; expected GNU make, or controller.backend = python")
    return cc


def compile_export(out) -> Path:
    """``make`` in the export folder ``out``; returns the library's path (ConfigError without a compiler, a
    failed build with the compiler's first error line)."""
    out = Path(out)
    done = subprocess.run(["make", "-s", f"CC={require_tools()}"], cwd=out, capture_output=True, text=True)
    if done.returncode != 0:
        lines = [line for line in (done.stderr + done.stdout).splitlines() if "error" in line] or [done.stderr.strip()]
        raise ConfigError(f"controller.backend = c: the exported NMPC in {out} did not compile: {lines[0].strip()}")
    return out / "libnmpc.so"


class CompiledNmpc:
    """The compiled library of an export in the loop, through ctypes: :meth:`step` is ``nmpc_step``; ``estimator``
    (true | ekf) says which signals it takes (:data:`TRUTH` or :data:`MEASURED`)."""

    def __init__(self, library: Path, estimator: str, dt: float):
        self.handle = None
        self.lib = ctypes.CDLL(str(library))
        self.lib.nmpc_create.restype = ctypes.c_void_p
        self.lib.nmpc_reset.argtypes = [ctypes.c_void_p]
        self.lib.nmpc_free.argtypes = [ctypes.c_void_p]
        double_p = ctypes.POINTER(ctypes.c_double)
        self.lib.nmpc_step.argtypes = [ctypes.c_void_p, double_p, ctypes.c_double, ctypes.c_int, ctypes.c_double,
                                       double_p]
        self.handle = self.lib.nmpc_create()
        if not self.handle:
            raise MemoryError("nmpc_create: out of memory")
        self.ekf, self.dt = estimator == "ekf", dt
        self.y, self.out = (ctypes.c_double * 5)(), (ctypes.c_double * 7)()
        self.last_mwd = None

    def reset(self) -> None:
        """Back to rest (``nmpc_reset``)."""
        self.lib.nmpc_reset(self.handle)
        self.last_mwd = None

    def _inputs(self, t: float, y: dict) -> list[float]:
        if not self.ekf:
            truth = y["truth"]
            return [float(truth.get(name, math.nan)) for name in TRUTH]
        mwd, taken = y.get("omega_bit_mwd"), y.get("omega_bit_mwd_time", math.nan)
        new = mwd is not None and math.isfinite(taken) and taken != self.last_mwd  # each sample once, by its time
        if new and t - taken > 0.5 * self.dt:
            raise ConfigError(f"controller.backend = c: the exported EKF fuses an MWD sample at the sample it arrives "
                              f"at, and this one was taken {t - taken:.3g} s before (measurement.mwd_delay); expected "
                              "measurement.mwd_delay = 0, or controller.backend = python or casadi (which fuse it at "
                              "its time)")
        if new:
            self.last_mwd = taken
        return [float(y["omega_td"]), float(y["torque_surface"]), float(y.get("current", math.nan)),
                float(mwd) if new else math.nan, 1.0 if new else 0.0]

    def step(self, t: float, y: dict, r: float, finite: bool, fallback: float | None) -> tuple:
        """``nmpc_step`` on the measurements ``y`` (the loop's dict) of the sample at ``t`` [s]: (command [N·m], ok,
        iterations, unconverged nodes, source, estimated bit speed [rad/s], estimated disturbance [N·m])."""
        for i, value in enumerate(self._inputs(t, y)):
            self.y[i] = value
        self.lib.nmpc_step(self.handle, self.y, float(r), int(finite),
                           math.nan if fallback is None else float(fallback), self.out)
        out = self.out
        return out[0], bool(out[1]), int(out[2]), int(out[3]), SOURCES[int(out[4])], out[5], out[6]

    def __del__(self):
        if self.handle:
            self.lib.nmpc_free(self.handle)
            self.handle = None


def _cache_root() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "stickslip-workbench" / "nmpc"


def compiled_nmpc(nmpc) -> CompiledNmpc:
    """``nmpc`` exported and compiled into the cache (``$XDG_CACHE_HOME/stickslip-workbench/nmpc/<digest>``, reused
    while the generated sources are the same), loaded."""
    require_tools()
    staging = _cache_root() / f"staging-{os.getpid()}"
    if staging.exists():
        shutil.rmtree(staging)
    manifest = export_nmpc(nmpc, staging)
    digest = hashlib.sha256(json.dumps(manifest["sources"], sort_keys=True).encode()).hexdigest()[:20]
    target = _cache_root() / digest
    if not (target / "libnmpc.so").is_file():
        compile_export(staging)
        if target.exists():  # a folder left by a build that did not finish
            shutil.rmtree(target, ignore_errors=True)
        try:
            os.replace(staging, target)  # atomic: another process sees the whole folder or none
        except OSError:  # another process got there first with the same sources
            pass
    shutil.rmtree(staging, ignore_errors=True)
    return CompiledNmpc(target / "libnmpc.so", nmpc.settings["estimator"], nmpc.dt)
