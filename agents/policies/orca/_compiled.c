/*
 * The ORCA policy's decision loop in C: ORCAPolicy.act_batch one observation row at a time.
 *
 * This is the numpy kernels of solver.py (RVO2's Agent::computeNewVelocity for agent
 * neighbours) and policy.py's reading of observations, written as plain loops over one
 * decision, with every float operation of the numpy path in the same order and precision
 * (float32 for the solver, float64 for the radii and the preferred velocity). It must be
 * compiled without floating-point contraction (-ffp-contract=off, no -ffast-math): a fused
 * multiply-add would round differently. The test-suite checks it against the numpy path bit
 * for bit (tests/agents/test_orca_compiled.py).
 *
 * Python interface (module crowdnav_pz.agents.policies.orca._compiled):
 *
 *   act_rows(observations, params, out) -> int
 *
 *   observations  buffer of B * W native float32, C order: B rows of width W = 9 + 5 k
 *                 (flat, or with W as its last axis)
 *   params        bytes of PARAM_COUNT float64 (see enum below)
 *   out           writable buffer of B * 2 float32: the velocities (vx, vy), m/s
 *
 * Returns B when every row was decided; -1 when the input is not one the loop takes (a width
 * that is not 9 + 5 k with k <= MAX_OTHERS, a buffer that is not native float32 or not
 * aligned for float) or a row is not valid (a non-finite value, a negative radius or v_pref):
 * the caller then takes the numpy path, which raises the error naming the value. Raises
 * TypeError/ValueError for malformed arguments: a params value out of its range (each is
 * checked before any conversion, so no out-of-range double is ever cast to an integer), a
 * width that disagrees with the observations' last axis, an out buffer that is not writable
 * aligned float32 of B * 2. Every size is computed without overflow: width <= MAX_WIDTH, so
 * width * sizeof(float) and B * 2 * sizeof(float) stay far below PY_SSIZE_T_MAX.
 *
 * The module's constants MAX_NEIGHBORS and MAX_OTHERS are policy.py's bounds (tested equal).
 * scripts/sanitize_orca.sh builds this file with AddressSanitizer and UBSan and fuzzes it
 * against the numpy path (docs/robustness.md).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <float.h>
#include <math.h>
#include <stdalign.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(__FAST_MATH__)
#error "compile without -ffast-math: the results must equal the numpy path bit for bit"
#endif

enum {
    P_INV_TIME_STEP,    /* float32 1 / time_step, as a double */
    P_INV_TIME_HORIZON, /* float32 1 / time_horizon */
    P_REACH_SQ,         /* float32 neighbor_dist ** 2 */
    P_MAX_NEIGHBORS,    /* integer >= 0 */
    P_RADIUS_MARGIN,    /* float64 metres added to every radius first */
    P_SAFETY_SPACE,     /* float64 metres added second (when P_HAS_SAFETY) */
    P_HAS_SAFETY,       /* 0 or 1 */
    P_HAS_ROTATION,     /* 0 or 1 */
    P_COS,              /* float64 tie-break rotation */
    P_SIN,
    P_LP3_LIMIT,        /* float32 1 + LP3_SPEED_TOLERANCE */
    PARAM_COUNT
};

#define SELF_SIZE 9
#define OTHER_SIZE 5
#define STACK_LINES 32
#define MAX_NEIGHBORS 10000     /* api.MAX_NEIGHBORS */
#define MAX_OTHERS 1000000      /* policy.MAX_OTHERS */
#define MAX_WIDTH (SELF_SIZE + OTHER_SIZE * MAX_OTHERS)

static const float RVO_EPSILON = 1e-5f;

typedef struct {
    float dx, dy, px, py;
} Line;

typedef struct {
    float inv_time_step, inv_time_horizon, reach_sq;
    Py_ssize_t max_neighbors;
    double radius_margin, safety_space, cos, sin;
    int has_safety, has_rotation;
    float lp3_limit;
} Params;

/* numpy's minimum and maximum: NaN if either operand is NaN. */
static inline float np_min(float a, float b) {
    if (isnan(a) || isnan(b)) return NAN;
    return a < b ? a : b;
}

static inline float np_max(float a, float b) {
    if (isnan(a) || isnan(b)) return NAN;
    return a > b ? a : b;
}

/* det(d, p - (x, y)) > 0: (x, y) violates the line (solver.py's violation test). */
static inline float violation(const Line *line, float x, float y) {
    return line->dx * (line->py - y) - line->dy * (line->px - x);
}

/* linearProgram1 on line i of lines[0 .. i] (solver._linear_program1 for one line).
 * Returns 1 and the candidate in (*x, *y) when feasible, else 0. */
static int linear_program1(const Line *lines, const unsigned char *active, Py_ssize_t i,
                           float radius_sq, float ox, float oy, int direction_opt, float *x,
                           float *y) {
    const Line *li = &lines[i];
    float dot = li->px * li->dx + li->py * li->dy;
    float discriminant = dot * dot + radius_sq - (li->px * li->px + li->py * li->py);
    int feasible = discriminant >= 0.0f;
    float root = sqrtf(np_max(discriminant, 0.0f));
    float minus_dot = -dot;
    float t_left = minus_dot - root;
    float t_right = minus_dot + root;
    for (Py_ssize_t j = 0; j < i; ++j) {
        if (active != NULL && !active[j]) continue; /* an all-zero line bounds nothing */
        const Line *lj = &lines[j];
        float denominator = li->dx * lj->dy - li->dy * lj->dx;
        float numerator = lj->dx * (li->py - lj->py) - lj->dy * (li->px - lj->px);
        if (fabsf(denominator) <= RVO_EPSILON) {
            if (numerator < 0.0f) feasible = 0;
            continue;
        }
        float t = numerator / denominator;
        if (denominator > RVO_EPSILON) {
            t_right = np_min(t_right, t);
        } else if (denominator < -RVO_EPSILON) {
            t_left = np_max(t_left, t);
        }
    }
    if (!(t_left <= t_right)) feasible = 0;
    if (!feasible) return 0;
    float t_best;
    if (direction_opt) {
        t_best = ox * li->dx + oy * li->dy > 0.0f ? t_right : t_left;
    } else {
        float along = li->dx * (ox - li->px) + li->dy * (oy - li->py);
        t_best = np_min(np_max(along, t_left), t_right);
    }
    *x = li->px + t_best * li->dx;
    *y = li->py + t_best * li->dy;
    return 1;
}

/* linearProgram2 (solver._linear_program2 for one decision): the result in (*x, *y);
 * returns the failing line, or count when none failed. */
static Py_ssize_t linear_program2(const Line *lines, const unsigned char *active,
                                  Py_ssize_t count, float radius, float ox, float oy,
                                  int direction_opt, float *x, float *y) {
    float radius_sq = radius * radius;
    float rx, ry;
    if (direction_opt) {
        rx = ox * radius;
        ry = oy * radius;
    } else {
        float norm_sq = ox * ox + oy * oy;
        if (norm_sq > radius_sq) {
            float inv_norm = 1.0f / sqrtf(norm_sq);
            rx = (ox * inv_norm) * radius;
            ry = (oy * inv_norm) * radius;
        } else {
            rx = ox;
            ry = oy;
        }
    }
    Py_ssize_t fail = count;
    for (Py_ssize_t i = 0; i < count; ++i) {
        if (active != NULL && !active[i]) continue;
        if (violation(&lines[i], rx, ry) > 0.0f) {
            float cx, cy;
            if (!linear_program1(lines, active, i, radius_sq, ox, oy, direction_opt, &cx, &cy)) {
                fail = i;
                break;
            }
            rx = cx;
            ry = cy;
        }
    }
    *x = rx;
    *y = ry;
    return fail;
}

/* linearProgram3 from line begin (solver._linear_program3 for one decision, no obstacle
 * lines); (*x, *y) holds the start and receives the result. projected: room for count lines. */
static void linear_program3(const Line *lines, const unsigned char *active, Py_ssize_t count,
                            Py_ssize_t begin, float radius, float *x, float *y,
                            Line *projected) {
    float rx = *x, ry = *y;
    float distance = 0.0f;
    for (Py_ssize_t i = begin; i < count; ++i) {
        if (!active[i]) continue;
        const Line *li = &lines[i];
        if (!(violation(li, rx, ry) > distance)) continue;
        Py_ssize_t size = 0;
        for (Py_ssize_t j = 0; j < i; ++j) {
            if (!active[j]) continue;
            const Line *lj = &lines[j];
            float determinant = li->dx * lj->dy - li->dy * lj->dx;
            int parallel = fabsf(determinant) <= RVO_EPSILON;
            if (parallel && li->dx * lj->dx + li->dy * lj->dy > 0.0f) continue;
            Line *line = &projected[size++];
            if (parallel) {
                line->px = 0.5f * (li->px + lj->px);
                line->py = 0.5f * (li->py + lj->py);
            } else {
                float along =
                    (lj->dx * (li->py - lj->py) - lj->dy * (li->px - lj->px)) / determinant;
                line->px = li->px + along * li->dx;
                line->py = li->py + along * li->dy;
            }
            float difference_x = lj->dx - li->dx, difference_y = lj->dy - li->dy;
            float norm = sqrtf(difference_x * difference_x + difference_y * difference_y);
            float inv_norm = 1.0f / (norm > 0.0f ? norm : 1.0f);
            line->dx = difference_x * inv_norm;
            line->dy = difference_y * inv_norm;
        }
        float cx, cy;
        if (linear_program2(projected, NULL, size, radius, -li->dy, li->dx, 1, &cx, &cy) ==
            size) {
            rx = cx;
            ry = cy;
        }
        distance = violation(li, rx, ry);
    }
    *x = rx;
    *y = ry;
}

/* The row is decidable: finite in float32, radii and v_pref >= 0. */
static int valid_row(const float *row, Py_ssize_t width) {
    for (Py_ssize_t c = 0; c < width; ++c) {
        if (!(fabsf(row[c]) <= FLT_MAX)) return 0;
    }
    if (!(row[4] >= 0.0f) || !(row[7] >= 0.0f)) return 0;
    for (Py_ssize_t c = SELF_SIZE + 4; c < width; c += OTHER_SIZE) {
        if (!(row[c] >= 0.0f)) return 0;
    }
    return 1;
}

static inline float padded_radius(float radius, const Params *p) {
    double wide = (double)radius + p->radius_margin;
    if (p->has_safety) wide = wide + p->safety_space;
    return (float)wide;
}

/* One decision (policy.ORCAPolicy.act_batch on one row). Work arrays: lines, active and
 * projected hold room for max(count, 1) lines, order and keys for count candidates. */
static void decide(const float *row, Py_ssize_t candidates, const Params *p, Line *lines,
                   unsigned char *active, Line *projected, Py_ssize_t *order, float *keys,
                   float *out) {
    const float px = row[0], py = row[1], vx = row[2], vy = row[3];
    const float radius = padded_radius(row[4], p);
    const float v_pref = row[7];
    Py_ssize_t count = p->max_neighbors < candidates ? p->max_neighbors : candidates;

    /* The nearest in-range candidates, in distance order, ties in input order (a stable
     * insertion into the first `count` places, as RVO2's insertAgentNeighbor). */
    Py_ssize_t found = 0;
    for (Py_ssize_t k = 0; k < candidates && count > 0; ++k) {
        const float *other = row + SELF_SIZE + OTHER_SIZE * k;
        float rpx = other[0] - px, rpy = other[1] - py;
        float dist_sq = rpx * rpx + rpy * rpy;
        if (!(dist_sq < p->reach_sq)) continue;
        Py_ssize_t place = found < count ? found++ : count;
        if (place == count && !(dist_sq < keys[count - 1])) continue;
        if (place == count) place = count - 1;
        while (place > 0 && dist_sq < keys[place - 1]) {
            keys[place] = keys[place - 1];
            order[place] = order[place - 1];
            --place;
        }
        keys[place] = dist_sq;
        order[place] = k;
    }

    for (Py_ssize_t n = 0; n < count; ++n) {
        Line *line = &lines[n];
        if (n >= found) {
            memset(line, 0, sizeof *line);
            active[n] = 0;
            continue;
        }
        const float *other = row + SELF_SIZE + OTHER_SIZE * order[n];
        float rpx = other[0] - px, rpy = other[1] - py;
        float rvx = vx - other[2], rvy = vy - other[3];
        float dist_sq = rpx * rpx + rpy * rpy;
        float combined_radius = radius + padded_radius(other[4], p);
        float combined_sq = combined_radius * combined_radius;
        int collision = dist_sq <= combined_sq;
        float inv_horizon = collision ? p->inv_time_step : p->inv_time_horizon;
        float wx = rvx - inv_horizon * rpx, wy = rvy - inv_horizon * rpy;
        float w_sq = wx * wx + wy * wy;
        int circle = collision;
        if (!collision) {
            float w_dot_p = wx * rpx + wy * rpy;
            circle = w_dot_p < 0.0f && w_dot_p * w_dot_p > combined_sq * w_sq;
        }
        float offset_x, offset_y;
        if (circle) {
            float w_len = sqrtf(w_sq);
            if (w_len == 0.0f) { /* degenerate: inactive */
                memset(line, 0, sizeof *line);
                active[n] = 0;
                continue;
            }
            float inv_len = 1.0f / w_len;
            float scale = combined_radius * inv_horizon - w_len;
            float ux = wx * inv_len, uy = wy * inv_len;
            line->dx = uy;
            line->dy = -ux;
            offset_x = scale * ux;
            offset_y = scale * uy;
        } else {
            float leg = sqrtf(dist_sq - combined_sq);
            float inv_dist_sq = 1.0f / dist_sq;
            float det = rpx * wy - rpy * wx;
            float side_leg = copysignf(leg, nextafterf(det, -INFINITY));
            line->dx = (rpx * side_leg - rpy * combined_radius) * inv_dist_sq;
            line->dy = (rpx * combined_radius + rpy * side_leg) * inv_dist_sq;
            float v_dot_leg = rvx * line->dx + rvy * line->dy;
            offset_x = v_dot_leg * line->dx - rvx;
            offset_y = v_dot_leg * line->dy - rvy;
        }
        line->px = vx + 0.5f * offset_x;
        line->py = vy + 0.5f * offset_y;
        active[n] = 1;
    }

    /* CrowdNav's preferred velocity, in float64, then float32 as RVO2 stores it. */
    double to_x = (double)row[5] - (double)px, to_y = (double)row[6] - (double)py;
    double distance = sqrt(to_x * to_x + to_y * to_y);
    double wide_v_pref = (double)v_pref;
    if (distance > wide_v_pref) {
        double scale = wide_v_pref / distance;
        to_x = to_x * scale;
        to_y = to_y * scale;
    }
    if (p->has_rotation) {
        double turned_x = p->cos * to_x - p->sin * to_y;
        double turned_y = p->sin * to_x + p->cos * to_y;
        to_x = turned_x;
        to_y = turned_y;
    }

    float x, y;
    Py_ssize_t fail =
        linear_program2(lines, active, count, v_pref, (float)to_x, (float)to_y, 0, &x, &y);
    if (fail < count) {
        linear_program3(lines, active, count, fail, v_pref, &x, &y, projected);
        float speed = hypotf(x, y);
        if (speed > v_pref * p->lp3_limit) { /* policy._cap_lp3_speed */
            float scale = v_pref / speed;
            x = x * scale;
            y = y * scale;
        }
    }
    out[0] = x;
    out[1] = y;
}

/* ValueError "params[name]=value must be ..." (doubles formatted through a Python float). */
static int bad_param(const char *name, double value, const char *accepted) {
    PyObject *number = PyFloat_FromDouble(value);
    if (number != NULL) {
        PyErr_Format(PyExc_ValueError, "params[%s]=%R must be %s", name, number, accepted);
        Py_DECREF(number);
    }
    return 0;
}

/* value is a finite double in [low, high] (NaN fails both comparisons). */
static inline int in_range(double value, double low, double high) {
    return value >= low && value <= high;
}

static int read_params(PyObject *object, Params *p) {
    if (!PyBytes_Check(object) || PyBytes_GET_SIZE(object) != PARAM_COUNT * sizeof(double)) {
        PyErr_Format(PyExc_TypeError, "params must be bytes of %d float64", PARAM_COUNT);
        return 0;
    }
    double v[PARAM_COUNT]; /* a copy: a bytes object's buffer need not be double-aligned */
    memcpy(v, PyBytes_AS_STRING(object), sizeof v);
    /* Every value is checked before it is converted: a float conversion of a double beyond
     * FLT_MAX, or an integer conversion beyond Py_ssize_t, is undefined behaviour in C. */
    if (!(in_range(v[P_INV_TIME_STEP], FLT_MIN, FLT_MAX)))
        return bad_param("inv_time_step", v[P_INV_TIME_STEP], "finite, > 0 and <= FLT_MAX");
    if (!(in_range(v[P_INV_TIME_HORIZON], FLT_MIN, FLT_MAX)))
        return bad_param("inv_time_horizon", v[P_INV_TIME_HORIZON], "finite, > 0 and <= FLT_MAX");
    if (!in_range(v[P_REACH_SQ], 0.0, FLT_MAX))
        return bad_param("reach_sq", v[P_REACH_SQ], "finite, >= 0 and <= FLT_MAX");
    if (!in_range(v[P_MAX_NEIGHBORS], 0.0, MAX_NEIGHBORS) ||
        v[P_MAX_NEIGHBORS] != floor(v[P_MAX_NEIGHBORS]))
        return bad_param("max_neighbors", v[P_MAX_NEIGHBORS], "an integer >= 0 and <= 10000");
    if (!in_range(v[P_RADIUS_MARGIN], 0.0, 1e4))
        return bad_param("radius_margin", v[P_RADIUS_MARGIN], ">= 0 and <= 1e4 (m)");
    if (!in_range(v[P_SAFETY_SPACE], 0.0, 1e4))
        return bad_param("safety_space", v[P_SAFETY_SPACE], ">= 0 and <= 1e4 (m)");
    if (v[P_HAS_SAFETY] != 0.0 && v[P_HAS_SAFETY] != 1.0)
        return bad_param("has_safety", v[P_HAS_SAFETY], "0 or 1");
    if (v[P_HAS_ROTATION] != 0.0 && v[P_HAS_ROTATION] != 1.0)
        return bad_param("has_rotation", v[P_HAS_ROTATION], "0 or 1");
    if (!in_range(v[P_COS], -1.0, 1.0)) return bad_param("cos", v[P_COS], "in [-1, 1]");
    if (!in_range(v[P_SIN], -1.0, 1.0)) return bad_param("sin", v[P_SIN], "in [-1, 1]");
    if (!in_range(v[P_LP3_LIMIT], 1.0, 2.0))
        return bad_param("lp3_limit", v[P_LP3_LIMIT], ">= 1 and <= 2");
    p->inv_time_step = (float)v[P_INV_TIME_STEP];
    p->inv_time_horizon = (float)v[P_INV_TIME_HORIZON];
    p->reach_sq = (float)v[P_REACH_SQ];
    p->max_neighbors = (Py_ssize_t)v[P_MAX_NEIGHBORS];
    p->radius_margin = v[P_RADIUS_MARGIN];
    p->safety_space = v[P_SAFETY_SPACE];
    p->has_safety = v[P_HAS_SAFETY] != 0.0;
    p->has_rotation = v[P_HAS_ROTATION] != 0.0;
    p->cos = v[P_COS];
    p->sin = v[P_SIN];
    p->lp3_limit = (float)v[P_LP3_LIMIT];
    return 1;
}

/* A buffer of native float32 items ("f", "=f" or "@f"; numpy's float32 gives "f"). */
static int native_float(const Py_buffer *view) {
    const char *format = view->format;
    if (view->itemsize != (Py_ssize_t)sizeof(float) || format == NULL) return 0;
    if (format[0] == '=' || format[0] == '@') ++format;
    return format[0] == 'f' && format[1] == '\0';
}

static inline int float_aligned(const void *address) {
    return (uintptr_t)address % alignof(float) == 0;
}

static PyObject *act_rows(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "act_rows(observations, width, params, out)");
        return NULL;
    }
    Py_ssize_t width = PyLong_AsSsize_t(args[1]);
    if (width == -1 && PyErr_Occurred()) return NULL;
    Params params = {0};
    if (!read_params(args[2], &params)) return NULL;
    Py_buffer in, out;
    if (PyObject_GetBuffer(args[0], &in, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return NULL;
    if (PyObject_GetBuffer(args[3], &out, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE | PyBUF_FORMAT) <
        0) {
        PyBuffer_Release(&in);
        return NULL;
    }
    Py_ssize_t result = -1;
    void *heap = NULL;
    if (!native_float(&out) || !float_aligned(out.buf)) {
        PyErr_SetString(PyExc_TypeError, "out must be a writable, aligned float32 buffer");
        goto done;
    }
    /* Not one the loop takes: the numpy path converts it or names the bad width. The width
     * bound comes first, so that width * sizeof(float) below cannot overflow. */
    if (!native_float(&in) || !float_aligned(in.buf) || width < SELF_SIZE ||
        width > MAX_WIDTH || (width - SELF_SIZE) % OTHER_SIZE) {
        goto done;
    }
    if (in.ndim > 1 && in.shape[in.ndim - 1] != width) { /* a flat buffer holds rows of width */
        PyErr_Format(PyExc_ValueError, "width %zd differs from the observations' last axis %zd",
                     width, in.shape[in.ndim - 1]);
        goto done;
    }
    Py_ssize_t row_bytes = width * (Py_ssize_t)sizeof(float);
    if (in.len % row_bytes) goto done;
    Py_ssize_t rows = in.len / row_bytes;
    if (out.len / (Py_ssize_t)(2 * sizeof(float)) != rows ||
        out.len % (Py_ssize_t)(2 * sizeof(float))) {
        PyErr_Format(PyExc_ValueError, "out must hold %zd float32, has %zd bytes", rows * 2,
                     out.len);
        goto done;
    }
    Py_ssize_t candidates = (width - SELF_SIZE) / OTHER_SIZE;
    Py_ssize_t room = params.max_neighbors < candidates ? params.max_neighbors : candidates;
    if (room < 1) room = 1;
    Line stack_lines[STACK_LINES], stack_projected[STACK_LINES];
    unsigned char stack_active[STACK_LINES];
    Py_ssize_t stack_order[STACK_LINES];
    float stack_keys[STACK_LINES];
    Line *lines = stack_lines, *projected = stack_projected;
    unsigned char *active = stack_active;
    Py_ssize_t *order = stack_order;
    float *keys = stack_keys;
    if (room > STACK_LINES) {
        size_t bytes = (size_t)room * (2 * sizeof(Line) + 1 + sizeof(Py_ssize_t) + sizeof(float));
        heap = malloc(bytes);
        if (heap == NULL) {
            PyErr_NoMemory();
            goto done;
        }
        lines = (Line *)heap;
        projected = lines + room;
        order = (Py_ssize_t *)(projected + room);
        keys = (float *)(order + room);
        active = (unsigned char *)(keys + room);
    }
    const float *data = (const float *)in.buf;
    float *velocities = (float *)out.buf;
    for (Py_ssize_t b = 0; b < rows; ++b) {
        if (!valid_row(data + b * width, width)) goto done;
    }
    for (Py_ssize_t b = 0; b < rows; ++b) {
        decide(data + b * width, candidates, &params, lines, active, projected, order, keys,
               velocities + 2 * b);
    }
    result = rows;
done:
    free(heap);
    PyBuffer_Release(&in);
    PyBuffer_Release(&out);
    if (PyErr_Occurred()) return NULL;
    return PyLong_FromSsize_t(result);
}

static PyMethodDef methods[] = {
    {"act_rows", (PyCFunction)(void (*)(void))act_rows, METH_FASTCALL,
     "act_rows(observations, width, params, out) -> rows decided, or -1 for an invalid row"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_compiled",
    "ORCAPolicy's decisions in C, bit-identical to the numpy kernels (see _compiled.c).", -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__compiled(void) {
    PyObject *created = PyModule_Create(&module);
    if (created == NULL) return NULL;
    if (PyModule_AddIntConstant(created, "MAX_NEIGHBORS", MAX_NEIGHBORS) < 0 ||
        PyModule_AddIntConstant(created, "MAX_OTHERS", MAX_OTHERS) < 0) {
        Py_DECREF(created);
        return NULL;
    }
    return created;
}
