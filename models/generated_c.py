"""CasADi 3.8.2's generated C for a step with a QP solver inside, made to compute what the step
is meant to: the fixes every compiled copy of such a step gets (the C package's and the one the
Python controller loads, :func:`models.compiled.compiled`), so that the two run one code.

- **HPIPM's options complete.** The generated HPIPM call sets 28 of the 33 fields of its
  d_ocp_qp_ipm_arg on the stack and leaves dual_gap_max, lam0_min, t0_min, t0_init and
  update_fact_exit undefined (its Python plugin starts from HPIPM's defaults): measured, the C
  then stopped at a minimum step on the first sample. HPIPM's own defaults for the mode, set
  first, fill them as in Python.
- **A judged solver's flag does not end the step.** CasADi's caller returns on a QP solver's
  failure flag, while its Python evaluation goes on; a step that judges the QP's result itself
  (its KKT test) must go on too: the solver has written its iterate.
- **DAQP warm started.** The generated DAQP call clears each constraint's state before every
  solve and ignores the initial multipliers: every solve starts from an empty working set. The
  patch marks the constraints whose initial multiplier is nonzero active on the side its sign
  gives (CasADi's convention: < 0 at a lower bound, > 0 at an upper one; DAQP's sense bits:
  ACTIVE 1, LOWER 2, IMMUTABLE 4), which DAQP then factorises as its first working set (a
  working set that is not dual feasible is left by DAQP's own iterations).
- **DAQP's iteration limit.** The generated code takes DAQP's default settings whatever the
  solver's options say; a limit is set where the step asks for one.
- **DAQP's primal tolerance in single precision.** DAQP tests a constraint's violation as the
  difference of two numbers of the size of its unconstrained minimum's transform v = R^-T f (up
  to 1e3 in the condensed NMPC: a slack's price over the square root of its curvature), which
  float rounds to 6e-5, above DAQP's default primal tolerance of 1e-6: a constraint was added
  and dropped again until DAQP's cycle guard gave up (measured on the condensed NMPC's trace:
  167 of its 500 warm solves; with :data:`FLOAT_PRIMAL_TOLERANCE` none, two iterations a solve
  on average). A build with ``DAQP_SINGLE_PRECISION`` takes that tolerance; double keeps
  DAQP's default.
- **DAQP without the heap.** The generated DAQP call sets its workspace up with ``setup_daqp``
  and frees it with ``free_daqp_workspace`` / ``free_daqp_ldp`` on every solve: 16 ``malloc``
  and as many ``free`` a QP, which no ECU code standard allows inside a step. The patch points
  the workspace at static arrays sized at generation (the largest DAQP QP of the step, from
  the conics' signatures CasADi writes above their code) and sets it up as ``setup_daqp`` of
  the DAQP the casadi wheel bundles (0.5.0: its headers match that tag's) does, in the same
  order (``reset_daqp_workspace``, the LDP's ``update_ldp``, ``activate_constraints``), so the
  solve computes what it computed. One set of arrays: the step's DAQP solves run one after
  another, each setting the workspace up anew, and a package's step is not re-entrant
  (``CASADI_MAX_NUM_THREADS`` 1).
"""

from __future__ import annotations

import re

import casadi as ca

from models.compiled import compiled

# the casadi wheel's libraries a step's C links, by the CasADi conic inside it (none: libm)
LIBRARIES = {"hpipm": ("hpipm", "blasfeo"), "daqp": ("daqpstat",)}

# DAQP's primal tolerance where it computes in float (the module docstring)
FLOAT_PRIMAL_TOLERANCE = 1e-4
DAQP_SETTINGS = "daqp_default_settings(&p.settings);\n"
DAQP_FLOAT_SETTINGS = f"""{DAQP_SETTINGS}#ifdef DAQP_SINGLE_PRECISION
  p.settings.primal_tol = {FLOAT_PRIMAL_TOLERANCE:g}; /* regen-workbench: float's resolution */
#endif
"""
HPIPM_OPTIONS = re.compile(
    r"^( *)(p\.hpipm_options\.mu0 = (?:.*\n)*? *p\.hpipm_options\.mode = (\d+);)", re.MULTILINE
)
DAQP_SENSE = re.compile(
    r"(  for \(i=0;i<p_qp->na;\+\+i\) \{\n"
    r"    d->daqp\.sense\[p_qp->nx\+i\] = d_qp->lba\[i\]==d_qp->uba\[i\] \? 5 : 0;\n  \}\n)"
)
DAQP_WARM_START = r"""\1  /* regen-workbench: DAQP's first working set, the initial multipliers' */
  for (i=0;i<p_qp->nx+p_qp->na;++i) {
    const casadi_real* lam0 = i < p_qp->nx ? d_qp->lam_x0 : d_qp->lam_a0;
    casadi_real lam = lam0 ? lam0[i < p_qp->nx ? i : i - p_qp->nx] : 0;
    if (d->daqp.sense[i] & 4) continue;
    if (lam < 0) d->daqp.sense[i] |= 3;
    else if (lam > 0) d->daqp.sense[i] |= 1;
  }
"""

DAQP_SETUP = "  flag = setup_daqp(&d->daqp,&d->work,&(d->res.setup_time));\n"
DAQP_FREE = "  free_daqp_workspace(&d->work);\n  free_daqp_ldp(&d->work);\n"
# a conic's signature as CasADi writes it above the conic's code: its n and its rows
CONIC = re.compile(r"/\* \w+:\(h\[(\d+)x\d+(?:,\d+nz)?\],g\[\d+\],a\[(\d+)x\d+(?:,\d+nz)?\]")
DAQP_STATIC = """/* regen-workbench: DAQP's workspace in static memory (no setup_daqp, no free) */
#define REGEN_DAQP_N {n}
#define REGEN_DAQP_M {m}
int update_ldp(const int mask, DAQPWorkspace *work);
static c_float regen_daqp_lam[REGEN_DAQP_N+1], regen_daqp_lam_star[REGEN_DAQP_N+1];
static c_float regen_daqp_D[REGEN_DAQP_N+1], regen_daqp_xldl[REGEN_DAQP_N+1];
static c_float regen_daqp_zldl[REGEN_DAQP_N+1], regen_daqp_L[(REGEN_DAQP_N+1)*(REGEN_DAQP_N+2)/2];
static c_float regen_daqp_u[REGEN_DAQP_N], regen_daqp_xold[REGEN_DAQP_N];
static c_float regen_daqp_v[REGEN_DAQP_N];
static c_float regen_daqp_Rinv[(REGEN_DAQP_N+1)*REGEN_DAQP_N/2];
static c_float regen_daqp_M[REGEN_DAQP_N*REGEN_DAQP_M], regen_daqp_scaling[REGEN_DAQP_M];
static c_float regen_daqp_dupper[REGEN_DAQP_M], regen_daqp_dlower[REGEN_DAQP_M];
static int regen_daqp_WS[REGEN_DAQP_N+1], regen_daqp_sense[REGEN_DAQP_M];
/* setup_daqp (DAQP 0.5.0) on the static arrays: allocate_daqp_workspace, setup_daqp_ldp,
   setup_daqp_bnb (no binary constraints), activate_constraints, in that order */
static int regen_daqp_setup(DAQPProblem* qp, DAQPWorkspace* work) {{
  int i, mask = UPDATE_M + UPDATE_d + UPDATE_sense;
  if (qp->n > REGEN_DAQP_N || qp->m > REGEN_DAQP_M) return EXIT_INFEASIBLE;
  work->n = qp->n;
  work->lam = regen_daqp_lam; work->lam_star = regen_daqp_lam_star; work->WS = regen_daqp_WS;
  work->D = regen_daqp_D; work->xldl = regen_daqp_xldl; work->zldl = regen_daqp_zldl;
  work->L = regen_daqp_L; work->u = regen_daqp_u; work->x = work->u;
  work->xold = regen_daqp_xold; work->bnb = 0;
  reset_daqp_workspace(work);
  work->m = qp->m; work->ms = qp->ms; work->qp = qp;
  work->scaling = regen_daqp_scaling;
  for (i = 0; i < qp->ms; ++i) work->scaling[i] = 1;
  work->M = regen_daqp_M; work->dupper = regen_daqp_dupper; work->dlower = regen_daqp_dlower;
  work->sense = regen_daqp_sense; work->RinvD = 0;
  work->Rinv = qp->H ? regen_daqp_Rinv : 0;
  if (qp->H) mask += UPDATE_Rinv;
  work->v = qp->f || work->settings->eps_prox != 0 ? regen_daqp_v : 0;
  if (work->v) mask += UPDATE_v;
  i = update_ldp(mask, work);
  if (i < 0) return i;
  return activate_constraints(work);
}}
"""


def _daqp_static(source: str) -> str:
    """``source`` with DAQP's workspace in static memory (the module docstring)."""
    sizes = [(int(n), int(n) + int(rows)) for n, rows in CONIC.findall(source)]
    if not sizes or source.count(DAQP_SETUP) != 1 or source.count(DAQP_FREE) != 1:
        raise ValueError("the generated DAQP call no longer sets up and frees its workspace")
    n, m = (max(size[i] for size in sizes) for i in (0, 1))
    solve = source.index("int casadi_daqp_solve(")
    source = source[:solve] + DAQP_STATIC.format(n=n, m=m) + source[solve:]
    source = source.replace(DAQP_SETUP, "  flag = regen_daqp_setup(&d->daqp,&d->work);\n")
    return source.replace(DAQP_FREE, "")


def _function_of(source: str, name: str) -> tuple[str, int]:
    """The generated C function (``casadi_fN``) of the CasADi Function ``name`` and where its
    definition starts."""
    found = re.search(rf"/\* {re.escape(name)}:\(.*?\*/\nstatic int (casadi_f\d+)\(", source)
    if found is None:
        raise ValueError(f"no generated function {name!r} in the step's C")
    return found.group(1), found.start()


def patched(source: str, judged: tuple[str, ...], limits: dict[str, int] | None = None) -> str:
    """``source`` with the fixes of the module docstring: ``judged`` names the step's QP
    solvers whose flag the step judges, ``limits`` a DAQP solver's iteration limit by name.
    ValueError where the code CasADi generated no longer has the expected shape."""
    source = HPIPM_OPTIONS.sub(
        r"\1d_ocp_qp_ipm_arg_set_default(\3, &p.hpipm_options);\n\1\2", source
    )
    if "casadi_daqp_solve" in source:
        source, count = DAQP_SENSE.subn(DAQP_WARM_START, source)
        if count != 1:
            raise ValueError("the generated DAQP call no longer sets the constraints' sense")
        source = _daqp_static(source)
    for name, limit in (limits or {}).items():
        _, start = _function_of(source, name)
        end = source.index(DAQP_SETTINGS, start) + len(DAQP_SETTINGS)
        source = f"{source[:end]}  p.settings.iter_limit = {limit};\n{source[end:]}"
    source = source.replace(DAQP_SETTINGS, DAQP_FLOAT_SETTINGS)
    for name in judged:
        f, _ = _function_of(source, name)
        call = re.compile(rf"if \({f}\(([^()]*)\)\) return 1;")
        source, count = call.subn(rf"{f}(\1); /* {name}: its flag is judged by the step */", source)
        # a solver with memory (DAQP) is checked out, called, released, then its flag tested
        stateful = re.compile(
            rf"(flag = {f}\([^()]*\);\n *{f}_release\(mid\);\n *)if \(flag\) return 1;"
        )
        source, more = stateful.subn(
            rf"\1(void)flag; /* {name}: its flag is judged by the step */", source
        )
        count += more
        if count == 0:
            raise ValueError(f"no call of {name!r} in the step's C")
    return source


def compiled_step(
    f: ca.Function,
    judged: tuple[str, ...],
    limits: dict[str, int] | None = None,
    libraries: tuple[str, ...] = (),
    optimisation: str = "-O2",
) -> ca.Function:
    """The step ``f`` compiled as its C package compiles it (:func:`patched` with ``judged``
    and ``limits``, linked with the casadi wheel's ``libraries``), for the Python controller
    to run the package's code."""
    return compiled(f, optimisation, lambda source: patched(source, judged, limits), libraries)
