/* Reproduces fmu_sources/dmp/demonstration.py: from_arrays, from_csv, minimum_jerk (and the
 * numpy.gradient they use). Runs at initialization only: malloc is allowed, and everything that is
 * not handed back in the DmpDemonstration is freed before returning. */
#include "demonstration.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "kernels.h" /* dmp_repr, dmp_repr_list */

#define COLUMNS 14 /* CSV_COLUMNS */
static const char *const CSV_COLUMNS[COLUMNS] = {"t",  "x",   "y",   "z",   "dx", "dy", "dz",
                                                 "ddx", "ddy", "ddz", "qw", "qx", "qy", "qz"};
/* the groups _POSITION, _VELOCITY, _ACCELERATION, _ORIENTATION: first column and size */
static const int GROUP_FIRST[4] = {0, 4, 7, 10};
static const int GROUP_SIZE[4] = {4, 3, 3, 4};

void dmp_demo_free(DmpDemonstration *demo) {
    if (!demo) return;
    free(demo->t); /* one block: t, y, yd, ydd */
    demo->t = demo->y = demo->yd = demo->ydd = NULL;
    demo->n = 0;
}

static int demo_alloc(DmpDemonstration *demo, int n) {
    double *block = malloc(sizeof(double) * (size_t)n * 10);
    if (!block) return 0;
    demo->n = n;
    demo->t = block;
    demo->y = block + n;
    demo->yd = block + 4 * (size_t)n;
    demo->ydd = block + 7 * (size_t)n;
    return 1;
}

/* numpy.gradient(f, t, axis=0, edge_order): second-order central differences inside, one-sided
 * ones of order edge_order at the ends; the uniform form when np.diff(t) is constant. */
void dmp_gradient(const double *f, int n, int columns, const double *t, int edge_order, double *out) {
    int uniform = 1;
    double h = t[1] - t[0];
    for (int i = 1; i + 1 < n; i++) {
        if (t[i + 1] - t[i] != h) uniform = 0;
    }
#define F(i, a) f[(size_t)(i) * columns + (a)]
#define OUT(i, a) out[(size_t)(i) * columns + (a)]
    for (int i = 1; i + 1 < n; i++) {
        if (uniform) {
            for (int a = 0; a < columns; a++) OUT(i, a) = (F(i + 1, a) - F(i - 1, a)) / (2. * h);
        } else {
            double dx1 = t[i] - t[i - 1], dx2 = t[i + 1] - t[i];
            double ca = -(dx2) / (dx1 * (dx1 + dx2));
            double cb = (dx2 - dx1) / (dx1 * dx2);
            double cc = dx1 / (dx2 * (dx1 + dx2));
            for (int a = 0; a < columns; a++) OUT(i, a) = ca * F(i - 1, a) + cb * F(i, a) + cc * F(i + 1, a);
        }
    }
    if (edge_order == 1) {
        double dx0 = uniform ? h : t[1] - t[0], dxn = uniform ? h : t[n - 1] - t[n - 2];
        for (int a = 0; a < columns; a++) {
            OUT(0, a) = (F(1, a) - F(0, a)) / dx0;
            OUT(n - 1, a) = (F(n - 1, a) - F(n - 2, a)) / dxn;
        }
        return;
    }
    double ca, cb, cc;
    if (uniform) {
        ca = -1.5 / h, cb = 2. / h, cc = -0.5 / h;
    } else {
        double dx1 = t[1] - t[0], dx2 = t[2] - t[1];
        ca = -(2. * dx1 + dx2) / (dx1 * (dx1 + dx2));
        cb = (dx1 + dx2) / (dx1 * dx2);
        cc = -dx1 / (dx2 * (dx1 + dx2));
    }
    for (int a = 0; a < columns; a++) OUT(0, a) = ca * F(0, a) + cb * F(1, a) + cc * F(2, a);
    if (uniform) {
        ca = 0.5 / h, cb = -2. / h, cc = 1.5 / h;
    } else {
        double dx1 = t[n - 2] - t[n - 3], dx2 = t[n - 1] - t[n - 2];
        ca = (dx2) / (dx1 * (dx1 + dx2));
        cb = -(dx2 + dx1) / (dx1 * dx2);
        cc = (2. * dx2 + dx1) / (dx2 * (dx1 + dx2));
    }
    for (int a = 0; a < columns; a++) OUT(n - 1, a) = ca * F(n - 3, a) + cb * F(n - 2, a) + cc * F(n - 1, a);
#undef F
#undef OUT
}

/* from_arrays: the checks and messages of the Python, in its order. */
NativeStatus dmp_demo_from_arrays(int n, const double *t, const double *y, const double *yd, const double *ydd,
                                  const double *q, DmpDemonstration *demo, char *why, size_t why_size) {
    char a[32], b[32];
    demo->n = 0;
    demo->t = NULL;
    if (n < 2) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "a demonstration needs at least 2 samples, got %d",
                             n < 0 ? 0 : n);
    }
    for (int i = 0; i < n; i++) {
        if (!isfinite(t[i])) {
            return native_refuse(why, why_size, NATIVE_REFUSED, "demonstration t has a non-finite value at index [%d]", i);
        }
    }
    for (int i = 0; i < 3 * n; i++) {
        if (!isfinite(y[i])) {
            return native_refuse(why, why_size, NATIVE_REFUSED,
                                 "demonstration y has a non-finite value at index [%d, %d]", i / 3, i % 3);
        }
    }
    for (int i = 0; i + 1 < n; i++) {
        if (!(t[i + 1] - t[i] > 0.0)) {
            return native_refuse(why, why_size, NATIVE_REFUSED,
                                 "demonstration time must be strictly increasing; t[%d] = %s, t[%d] = %s", i,
                                 dmp_repr(t[i], a, sizeof a), i + 1, dmp_repr(t[i + 1], b, sizeof b));
        }
    }
    if (!demo_alloc(demo, n)) return native_refuse(why, why_size, NATIVE_FAILED, "demonstration: out of memory");
    int edge = n >= 3 ? 2 : 1;
    memcpy(demo->y, y, sizeof(double) * 3 * (size_t)n);
    if (yd) {
        memcpy(demo->yd, yd, sizeof(double) * 3 * (size_t)n);
    } else {
        dmp_gradient(y, n, 3, t, edge, demo->yd);
    }
    if (ydd) {
        memcpy(demo->ydd, ydd, sizeof(double) * 3 * (size_t)n);
    } else {
        dmp_gradient(demo->yd, n, 3, t, edge, demo->ydd);
    }
    const char *names[2] = {"yd", "ydd"};
    const double *arrays[2] = {demo->yd, demo->ydd};
    for (int k = 0; k < 2; k++) {
        for (int i = 0; i < 3 * n; i++) {
            if (!isfinite(arrays[k][i])) {
                dmp_demo_free(demo);
                return native_refuse(why, why_size, NATIVE_REFUSED, "demonstration %s has non-finite values", names[k]);
            }
        }
    }
    if (q) { /* orientation_demonstration's check of the rows (its other checks cannot fail here) */
        for (int i = 0; i < n; i++) {
            const double *r = q + 4 * (size_t)i;
            double norm = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
            if (norm <= 1e-9) {
                dmp_demo_free(demo);
                return native_refuse(why, why_size, NATIVE_REFUSED,
                                     "demonstration orientation at row %d is a zero quaternion", i);
            }
        }
    }
    for (int i = 0; i < n; i++) demo->t[i] = t[i] - t[0];
    return NATIVE_OK;
}

/* minimum_jerk: t = linspace(0, T, samples), r = t / T (Flash & Hogan 1985). */
NativeStatus dmp_minimum_jerk(const double start[3], const double goal[3], double duration, int samples,
                              DmpDemonstration *demo, char *why, size_t why_size) {
    char text[128];
    demo->n = 0;
    demo->t = NULL;
    for (int a = 0; a < 3; a++) {
        if (!isfinite(start[a])) {
            return native_refuse(why, why_size, NATIVE_REFUSED, "start must be finite, got %s",
                                 dmp_repr_list(start, 3, text, sizeof text));
        }
    }
    for (int a = 0; a < 3; a++) {
        if (!isfinite(goal[a])) {
            return native_refuse(why, why_size, NATIVE_REFUSED, "goal must be finite, got %s",
                                 dmp_repr_list(goal, 3, text, sizeof text));
        }
    }
    if (!(isfinite(duration) && duration > 0.0)) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "duration must be a finite number > 0, got %s",
                             dmp_repr(duration, text, sizeof text));
    }
    if (samples < 2) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "samples must be an integer >= 2, got %d", samples);
    }
    if (!demo_alloc(demo, samples)) return native_refuse(why, why_size, NATIVE_FAILED, "demonstration: out of memory");
    double step = duration / (double)(samples - 1); /* np.linspace */
    double duration2 = duration * duration;
    for (int i = 0; i < samples; i++) {
        double t = i == samples - 1 ? duration : (double)i * step + 0.0;
        double r = t / duration;
        double r2 = r * r, r3 = pow(r, 3.0), r4 = pow(r, 4.0), r5 = pow(r, 5.0);
        demo->t[i] = t;
        for (int a = 0; a < 3; a++) {
            double span = goal[a] - start[a];
            demo->y[3 * i + a] = start[a] + span * (10 * r3 - 15 * r4 + 6 * r5);
            demo->yd[3 * i + a] = span * (30 * r2 - 60 * r3 + 30 * r4) / duration;
            demo->ydd[3 * i + a] = span * (60 * r - 180 * r2 + 120 * r3) / duration2;
        }
    }
    return NATIVE_OK;
}

/* ---- the CSV file --------------------------------------------------------------------------- */

/* Python's str.isspace for an ASCII byte (str.strip, float() strip these). */
static int py_space(unsigned char c) { return c == ' ' || (c >= '\t' && c <= '\r') || (c >= 0x1c && c <= 0x1f); }

/* [*begin, *end) stripped of Python whitespace at both ends. */
static void py_strip(const char **begin, const char **end) {
    while (*begin < *end && py_space((unsigned char)**begin)) (*begin)++;
    while (*end > *begin && py_space((unsigned char)(*end)[-1])) (*end)--;
}

/* repr() of the str [s, s + len): single quotes unless it holds ' and no ", escapes \\ \t \n \r,
 * other ASCII controls as \xhh; non-ASCII bytes (UTF-8) as they are. */
char *dmp_str_repr(const char *s, size_t len, char *buf, size_t size) {
    int has_single = memchr(s, '\'', len) != NULL, has_double = memchr(s, '"', len) != NULL;
    char quote = has_single && !has_double ? '"' : '\'';
    size_t used = 0;
#define PUT(...) used += (size_t)snprintf(buf + (used < size ? used : size), used < size ? size - used : 0, __VA_ARGS__)
    PUT("%c", quote);
    for (size_t i = 0; i < len; i++) {
        unsigned char c = (unsigned char)s[i];
        if (c == '\\' || c == (unsigned char)quote) PUT("\\%c", c);
        else if (c == '\t') PUT("\\t");
        else if (c == '\n') PUT("\\n");
        else if (c == '\r') PUT("\\r");
        else if (c < 0x20 || c == 0x7f) PUT("\\x%02x", c);
        else PUT("%c", c);
    }
    PUT("%c", quote);
#undef PUT
    return buf;
}

/* Python's float(text) for [s, e): whitespace stripped, [sign] digits with single underscores
 * between them, optional fraction and exponent, or inf / infinity / nan in any case. */
static int py_float(const char *s, const char *e, double *value) {
    py_strip(&s, &e);
    char clean[128];
    size_t len = (size_t)(e - s);
    if (len == 0) return 0;
    const char *p = s;
    size_t k = 0;
    char *copy = len < sizeof clean ? clean : malloc(len + 1);
    if (!copy) return 0;
    int ok = 0;
    if (p < e && (*p == '+' || *p == '-')) copy[k++] = *p++;
    size_t rest = (size_t)(e - p);
    const char *words[3] = {"inf", "infinity", "nan"};
    for (int w = 0; w < 3; w++) {
        if (rest == strlen(words[w])) {
            size_t i = 0;
            while (i < rest && (p[i] | 0x20) == words[w][i]) i++;
            if (i == rest) {
                double v = w == 2 ? NAN : INFINITY;
                *value = (s[0] == '-') ? -v : v;
                ok = 1;
                goto done;
            }
        }
    }
    {
        int digits = 0, state = 0; /* 0: integer part, 1: fraction, 2: exponent */
        int exponent_digits = 0;
        while (p < e) {
            char c = *p;
            if (c >= '0' && c <= '9') {
                if (state == 2) exponent_digits++;
                else digits++;
                copy[k++] = c;
            } else if (c == '_') { /* between two digits only */
                if (p == s || p + 1 >= e || !(p[-1] >= '0' && p[-1] <= '9') || !(p[1] >= '0' && p[1] <= '9')) goto done;
            } else if (c == '.' && state == 0) {
                state = 1;
                copy[k++] = c;
            } else if ((c == 'e' || c == 'E') && state < 2 && digits > 0) {
                state = 2;
                copy[k++] = c;
                if (p + 1 < e && (p[1] == '+' || p[1] == '-')) copy[k++] = *++p;
            } else {
                goto done;
            }
            p++;
        }
        if (digits == 0 || (state == 2 && exponent_digits == 0)) goto done;
        copy[k] = '\0';
        *value = strtod(copy, NULL);
        ok = 1;
    }
done:
    if (copy != clean) free(copy);
    return ok;
}

/* str(Path(path)): repeated slashes and "." parts dropped, no trailing slash, "" is ".". */
static void path_text(const char *path, char *out, size_t size) {
    size_t used = 0, len = strlen(path);
    if (size == 0) return;
    out[0] = '\0';
    if (path[0] == '/') {
        int two = len >= 2 && path[1] == '/' && (len == 2 || path[2] != '/'); /* POSIX keeps "//" */
        used += (size_t)snprintf(out, size, two ? "//" : "/");
    }
    size_t root = used;
    const char *p = path;
    while (*p) {
        while (*p == '/') p++;
        const char *q = p;
        while (*q && *q != '/') q++;
        size_t part = (size_t)(q - p);
        if (part && !(part == 1 && p[0] == '.')) {
            if (used > root && used + 1 < size) out[used++] = '/';
            for (size_t i = 0; i < part && used + 1 < size; i++) out[used++] = p[i];
            out[used] = '\0';
        }
        p = q;
    }
    if (used == 0) snprintf(out, size, ".");
}

/* The UTF-8 check of Path.read_text(): CPython's message for the first bad byte, or 0. */
static int utf8_error(const unsigned char *s, size_t len, char *msg, size_t size) {
    size_t i = 0;
    while (i < len) {
        unsigned char c = s[i];
        size_t need;
        unsigned char lo = 0x80, hi = 0xBF;
        if (c < 0x80) {
            i++;
            continue;
        } else if (c >= 0xC2 && c <= 0xDF) {
            need = 1;
        } else if (c >= 0xE0 && c <= 0xEF) {
            need = 2;
            if (c == 0xE0) lo = 0xA0;
            if (c == 0xED) hi = 0x9F;
        } else if (c >= 0xF0 && c <= 0xF4) {
            need = 3;
            if (c == 0xF0) lo = 0x90;
            if (c == 0xF4) hi = 0x8F;
        } else {
            snprintf(msg, size, "'utf-8' codec can't decode byte 0x%02x in position %zu: invalid start byte", c, i);
            return 1;
        }
        size_t j = 1;
        for (; j <= need; j++) {
            if (i + j >= len) { /* the data ends inside a character */
                if (j == 1) {
                    snprintf(msg, size, "'utf-8' codec can't decode byte 0x%02x in position %zu: unexpected end of data",
                             c, i);
                } else {
                    snprintf(msg, size, "'utf-8' codec can't decode bytes in position %zu-%zu: unexpected end of data",
                             i, i + j - 1);
                }
                return 1;
            }
            unsigned char d = s[i + j];
            unsigned char l = j == 1 ? lo : 0x80, h = j == 1 ? hi : 0xBF;
            if (d < l || d > h) {
                if (j == 1) {
                    snprintf(msg, size, "'utf-8' codec can't decode byte 0x%02x in position %zu: invalid continuation byte",
                             c, i);
                } else {
                    snprintf(msg, size,
                             "'utf-8' codec can't decode bytes in position %zu-%zu: invalid continuation byte", i,
                             i + j - 1);
                }
                return 1;
            }
        }
        i += need + 1;
    }
    return 0;
}

typedef struct {
    const char *begin, *end; /* the line's text, without its break */
    int number;              /* 1-based, as enumerate(splitlines(), 1) */
} Line;

/* Length of the line break at s (Python's universal newlines + str.splitlines), 0 if none. */
static size_t line_break(const char *s, const char *end) {
    unsigned char c = (unsigned char)s[0];
    if (c == '\r') return (s + 1 < end && s[1] == '\n') ? 2 : 1;
    if (c == '\n' || c == '\v' || c == '\f' || c == 0x1c || c == 0x1d || c == 0x1e) return 1;
    if (c == 0xC2 && s + 1 < end && (unsigned char)s[1] == 0x85) return 2;                     /* U+0085 */
    if (c == 0xE2 && s + 2 < end && (unsigned char)s[1] == 0x80 && ((unsigned char)s[2] & 0xFE) == 0xA8) return 3; /* U+2028/9 */
    return 0;
}

/* The comma-separated fields of [b, e): count, and the begin of field j. */
static int field_count(const char *b, const char *e) {
    int count = 1;
    for (const char *p = b; p < e; p++) count += *p == ',';
    return count;
}

static int column_index(const char *b, const char *e) {
    for (int c = 0; c < COLUMNS; c++) {
        if ((size_t)(e - b) == strlen(CSV_COLUMNS[c]) && memcmp(b, CSV_COLUMNS[c], (size_t)(e - b)) == 0) return c;
    }
    return -1;
}

static int numeric_row(const char *b, const char *e) {
    const char *f = b;
    for (const char *p = b;; p++) {
        if (p == e || *p == ',') {
            double v;
            if (!py_float(f, p, &v)) return 0;
            if (p == e) return 1;
            f = p + 1;
        }
    }
}

/* The body of from_csv once the text is in memory; frees nothing of the caller's. */
static NativeStatus parse_csv(const char *where, const char *text, size_t size, DmpDemonstration *demo, double **q_out,
                              char *why, size_t why_size) {
    char r1[256], r2[256];
    size_t capacity = 16, count = 0;
    Line *rows = malloc(sizeof(Line) * capacity);
    double *data = NULL;
    NativeStatus status = NATIVE_OK;
    if (!rows) return native_refuse(why, why_size, NATIVE_FAILED, "%s: out of memory", where);
    /* rows: the lines that are not blank nor # comments, with their numbers */
    const char *p = text, *end = text + size;
    int number = 0;
    while (p < end) {
        const char *b = p;
        size_t brk = 0;
        while (p < end && !(brk = line_break(p, end))) p++;
        const char *e = p;
        p += brk;
        number++;
        const char *sb = b, *se = e;
        py_strip(&sb, &se);
        if (sb == se || *sb == '#') continue;
        if (count == capacity) {
            Line *more = realloc(rows, sizeof(Line) * (capacity *= 2));
            if (!more) {
                free(rows);
                return native_refuse(why, why_size, NATIVE_FAILED, "%s: out of memory", where);
            }
            rows = more;
        }
        rows[count++] = (Line){b, e, number};
    }
    int names[COLUMNS]; /* the columns of the file, as indices of CSV_COLUMNS */
    int ncols = 4, first = 0;
    for (int j = 0; j < 4; j++) names[j] = j;
    if (count && !numeric_row(rows[0].begin, rows[0].end)) { /* _header_columns */
        int fields = field_count(rows[0].begin, rows[0].end);
        const char **fb = malloc(sizeof(char *) * 2 * (size_t)fields), **fe = fb + fields;
        if (!fb) {
            status = native_refuse(why, why_size, NATIVE_FAILED, "%s: out of memory", where);
            goto out;
        }
        const char *f = rows[0].begin;
        int j = 0;
        for (const char *q = rows[0].begin; j < fields; q++) {
            if (q == rows[0].end || *q == ',') {
                fb[j] = f, fe[j] = q;
                py_strip(&fb[j], &fe[j]);
                j++;
                f = q + 1;
            }
        }
        for (j = 0; j < fields && status == NATIVE_OK; j++) { /* each name known, and once */
            int c = column_index(fb[j], fe[j]);
            if (c < 0) {
                status = native_refuse(why, why_size, NATIVE_REFUSED,
                                       "%s: unknown column %s in the header; known: t, x, y, z, dx, dy, dz, ddx, ddy, "
                                       "ddz, qw, qx, qy, qz",
                                       where, dmp_str_repr(fb[j], (size_t)(fe[j] - fb[j]), r1, sizeof r1));
                break;
            }
            int times = 0;
            for (int i = 0; i < fields; i++) times += column_index(fb[i], fe[i]) == c;
            if (times > 1) {
                status = native_refuse(why, why_size, NATIVE_REFUSED, "%s: column '%s' appears %d times in the header",
                                       where, CSV_COLUMNS[c], times);
                break;
            }
            names[j] = c; /* at most 14 distinct names get here */
        }
        free(fb);
        if (status != NATIVE_OK) goto out;
        ncols = fields;
        for (int g = 0; g < 4; g++) {
            int present = 0, missing = -1;
            for (int m = GROUP_FIRST[g]; m < GROUP_FIRST[g] + GROUP_SIZE[g]; m++) {
                int found = 0;
                for (int i = 0; i < ncols; i++) found |= names[i] == m;
                present += found;
                if (!found && missing < 0) missing = m;
            }
            if ((present || g == 0) && present < GROUP_SIZE[g]) {
                char members[40] = "";
                for (int m = GROUP_FIRST[g]; m < GROUP_FIRST[g] + GROUP_SIZE[g]; m++) {
                    strcat(members, CSV_COLUMNS[m]);
                    if (m + 1 < GROUP_FIRST[g] + GROUP_SIZE[g]) strcat(members, ",");
                }
                status = native_refuse(why, why_size, NATIVE_REFUSED,
                                       "%s: the header lacks column '%s' (columns %s go together)", where,
                                       CSV_COLUMNS[missing], members);
                goto out;
            }
        }
        first = 1;
    } else if (count) { /* _positional_columns */
        ncols = field_count(rows[0].begin, rows[0].end);
        if (ncols != 4 && ncols != 7 && ncols != 10) {
            status = native_refuse(why, why_size, NATIVE_REFUSED,
                                   "%s: without a header a row has 4 columns t,x,y,z, 7 (+ dx,dy,dz) or 10 (+ "
                                   "ddx,ddy,ddz), got %d",
                                   where, ncols);
            goto out;
        }
        for (int j = 0; j < ncols; j++) names[j] = j;
    }
    int n = (int)(count - (size_t)first);
    data = malloc(sizeof(double) * ((size_t)n * (size_t)ncols + 1));
    if (!data) {
        status = native_refuse(why, why_size, NATIVE_FAILED, "%s: out of memory", where);
        goto out;
    }
    char joined[64] = "";
    for (int j = 0; j < ncols; j++) {
        strcat(joined, CSV_COLUMNS[names[j]]);
        if (j + 1 < ncols) strcat(joined, ",");
    }
    for (int i = 0; i < n; i++) {
        const Line *row = &rows[first + i];
        int values = field_count(row->begin, row->end);
        if (values != ncols) {
            status = native_refuse(why, why_size, NATIVE_REFUSED,
                                   "%s, line %d: must have %d columns %s on every row, got %d", where, row->number,
                                   ncols, joined, values);
            goto out;
        }
        const char *f = row->begin;
        int j = 0;
        for (const char *q = row->begin;; q++) {
            if (q == row->end || *q == ',') {
                if (!py_float(f, q, &data[(size_t)i * ncols + j])) {
                    const char *sb = f, *se = q;
                    py_strip(&sb, &se);
                    status = native_refuse(why, why_size, NATIVE_REFUSED,
                                           "%s is not a numeric CSV: line %d, column '%s' holds %s", where,
                                           row->number, CSV_COLUMNS[names[j]],
                                           dmp_str_repr(sb, (size_t)(se - sb), r1, sizeof r1));
                    goto out;
                }
                j++;
                if (q == row->end) break;
                f = q + 1;
            }
        }
    }
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < ncols; j++) {
            double v = data[(size_t)i * ncols + j];
            if (!isfinite(v)) {
                status = native_refuse(why, why_size, NATIVE_REFUSED, "%s, line %d, column '%s': non-finite value %s",
                                       where, rows[first + i].number, CSV_COLUMNS[names[j]], dmp_repr(v, r2, sizeof r2));
                goto out;
            }
        }
    }
    {
        /* the groups as arrays: t (n), y, yd, ydd (n x 3), q (n x 4) */
        int at[COLUMNS];
        for (int c = 0; c < COLUMNS; c++) at[c] = -1;
        for (int j = 0; j < ncols; j++) at[names[j]] = j;
        double *block = malloc(sizeof(double) * ((size_t)n * 14 + 1));
        if (!block) {
            status = native_refuse(why, why_size, NATIVE_FAILED, "%s: out of memory", where);
            goto out;
        }
        double *t = block, *y = block + n, *yd = block + 4 * (size_t)n, *ydd = block + 7 * (size_t)n,
               *q = block + 10 * (size_t)n;
        for (int i = 0; i < n; i++) {
            const double *r = data + (size_t)i * ncols;
            t[i] = r[at[0]];
            for (int c = 0; c < 3; c++) {
                y[3 * i + c] = r[at[1 + c]];
                if (at[4] >= 0) yd[3 * i + c] = r[at[4 + c]];
                if (at[7] >= 0) ydd[3 * i + c] = r[at[7 + c]];
            }
            for (int c = 0; c < 4; c++) {
                if (at[10] >= 0) q[4 * i + c] = r[at[10 + c]];
            }
        }
        char inner[512];
        status = dmp_demo_from_arrays(n, t, y, at[4] >= 0 ? yd : NULL, at[7] >= 0 ? ydd : NULL, at[10] >= 0 ? q : NULL,
                                      demo, inner, sizeof inner);
        if (status != NATIVE_OK) native_refuse(why, why_size, status, "%s: %s", where, inner);
        if (status == NATIVE_OK && q_out && at[10] >= 0) { /* the orientation rows, as read */
            *q_out = malloc(sizeof(double) * 4 * (size_t)n);
            if (*q_out) {
                memcpy(*q_out, q, sizeof(double) * 4 * (size_t)n);
            } else {
                dmp_demo_free(demo);
                status = native_refuse(why, why_size, NATIVE_FAILED, "%s: out of memory", where);
            }
        }
        free(block);
    }
out:
    free(data);
    free(rows);
    return status;
}

/* from_csv: read the file (it must be a regular file, UTF-8), then parse it (q_out: NULL, or the orientation rows). */
static NativeStatus read_csv(const char *path, DmpDemonstration *demo, double **q_out, char *why, size_t why_size) {
    char shown[1024], quoted[2100], where[2200];
    demo->n = 0;
    demo->t = NULL;
    path_text(path ? path : "", shown, sizeof shown);
    snprintf(where, sizeof where, "demonstration file %s", dmp_str_repr(shown, strlen(shown), quoted, sizeof quoted));
    const char *open_as = (path && path[0]) ? path : ".";
    struct stat info;
    if (stat(open_as, &info) != 0 || !S_ISREG(info.st_mode)) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "%s does not exist", where);
    }
    FILE *file = fopen(open_as, "rb");
    if (!file) return native_refuse(why, why_size, NATIVE_REFUSED, "%s does not exist", where);
    size_t capacity = (size_t)info.st_size + 1, size = 0;
    char *text = malloc(capacity);
    if (!text) {
        fclose(file);
        return native_refuse(why, why_size, NATIVE_FAILED, "%s: out of memory", where);
    }
    size = fread(text, 1, capacity - 1, file);
    fclose(file);
    char message[160];
    NativeStatus status;
    if (utf8_error((const unsigned char *)text, size, message, sizeof message)) {
        status = native_refuse(why, why_size, NATIVE_REFUSED, "%s", message); /* a UnicodeDecodeError */
    } else {
        status = parse_csv(where, text, size, demo, q_out, why, why_size);
    }
    free(text);
    return status;
}

NativeStatus dmp_demo_from_csv(const char *path, DmpDemonstration *demo, char *why, size_t why_size) {
    return read_csv(path, demo, NULL, why, why_size);
}

NativeStatus dmp_demo_from_csv_orientation(const char *path, DmpDemonstration *demo, double **q, char *why,
                                           size_t why_size) {
    *q = NULL;
    return read_csv(path, demo, q, why, why_size);
}
