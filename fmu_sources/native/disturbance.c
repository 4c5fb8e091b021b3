/* Reproduces fmu_sources/cores/disturbance/source.py (DisturbanceSource, compiled=False) and
 * fmu_sources/cores/disturbance/terms.py (the terms, load_force_table, ForceTable). See disturbance.h.
 *
 * The force table file is read as the numpy code reads it: Path(path).read_text() (UTF-8, universal
 * newlines), str.splitlines(), csv.reader (the "excel" dialect), float() per field. Messages are
 * the numpy ValueErrors' words, with Python's repr() of the strings and floats they quote.
 */
#include "disturbance.h"

#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const double PI = 3.141592653589793; /* math.pi */

/* ---- messages: text appended into (why, why_size), truncated, always terminated ------------------ */
typedef struct {
    char *s;
    size_t cap, len;
} Text;

static void text_put(Text *m, const char *s, size_t n) {
    for (size_t i = 0; i < n && m->len + 1 < m->cap; i++) m->s[m->len++] = s[i];
    if (m->cap) m->s[m->len] = '\0';
}

static void text_printf(Text *m, const char *fmt, ...) {
    char buf[256];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (n > 0) text_put(m, buf, (size_t)n < sizeof buf ? (size_t)n : sizeof buf - 1);
}

/* Python's repr() of a float: the shortest digits that read back to x, in repr's layout
 * ("1.0", "0.015", "1e-05", "1.5e+16", "-0.0", "nan", "inf"). */
static void text_repr_double(Text *m, double x) {
    const char *special = isnan(x) ? "nan" : isinf(x) ? (x > 0 ? "inf" : "-inf") : NULL;
    if (x == 0.0) special = signbit(x) ? "-0.0" : "0.0";
    if (special) {
        text_put(m, special, strlen(special));
        return;
    }
    char sci[48];
    for (int p = 1; p <= 17; p++) { /* printf and strtod share the locale's decimal point */
        snprintf(sci, sizeof sci, "%.*e", p - 1, x);
        if (strtod(sci, NULL) == x) break;
    }
    char digits[24];
    int nd = 0;
    const char *c = sci;
    for (; *c && *c != 'e'; c++)
        if (*c >= '0' && *c <= '9') digits[nd++] = *c;
    int exponent = atoi(c + 1);
    while (nd > 1 && digits[nd - 1] == '0') nd--; /* %.*e may pad */
    if (x < 0) text_put(m, "-", 1);
    if (exponent < -4 || exponent >= 16) { /* d.ddde+XX */
        text_put(m, digits, 1);
        if (nd > 1) {
            text_put(m, ".", 1);
            text_put(m, digits + 1, (size_t)nd - 1);
        }
        text_printf(m, "e%c%02d", exponent < 0 ? '-' : '+', abs(exponent));
    } else if (exponent < 0) { /* 0.000ddd */
        text_put(m, "0.", 2);
        for (int i = 0; i < -exponent - 1; i++) text_put(m, "0", 1);
        text_put(m, digits, (size_t)nd);
    } else { /* ddd.ddd, at least one decimal */
        for (int i = 0; i <= exponent; i++) text_put(m, i < nd ? digits + i : "0", 1);
        text_put(m, ".", 1);
        if (nd > exponent + 1)
            text_put(m, digits + exponent + 1, (size_t)(nd - exponent - 1));
        else
            text_put(m, "0", 1);
    }
}

/* Python's repr() of a list of floats: "[0.0, 1.5]". */
static void text_repr_list(Text *m, const double *x, size_t n) {
    text_put(m, "[", 1);
    for (size_t i = 0; i < n; i++) {
        if (i) text_put(m, ", ", 2);
        text_repr_double(m, x[i]);
    }
    text_put(m, "]", 1);
}

/* The code point of the UTF-8 character at s (n > 0 bytes, valid UTF-8) and its length. */
static unsigned long utf8_char(const char *s, size_t n, size_t *len) {
    const unsigned char *u = (const unsigned char *)s;
    size_t k = u[0] < 0x80 ? 1 : u[0] < 0xE0 ? 2 : u[0] < 0xF0 ? 3 : 4;
    if (k > n) k = n;
    unsigned long c = k == 1 ? u[0] : k == 2 ? (u[0] & 0x1Fu) : k == 3 ? (u[0] & 0x0Fu) : (u[0] & 0x07u);
    for (size_t i = 1; i < k; i++) c = (c << 6) | (u[i] & 0x3Fu);
    *len = k;
    return c;
}

/* Whether Python's str.isprintable() is false for a non-ASCII character: the controls, separators
 * and format characters of the Unicode database that matter in a text file (an approximation: the
 * C has no Unicode database, so an unassigned code point is printed as it is). */
static int non_printable(unsigned long c) {
    static const unsigned long ranges[][2] = {
        {0x80, 0xA0},       {0xAD, 0xAD},       {0x600, 0x605},     {0x61C, 0x61C},     {0x6DD, 0x6DD},
        {0x70F, 0x70F},     {0x180E, 0x180E},   {0x1680, 0x1680},   {0x2000, 0x200F},   {0x2028, 0x202F},
        {0x205F, 0x2064},   {0x2066, 0x206F},   {0x3000, 0x3000},   {0xD800, 0xF8FF},   {0xFEFF, 0xFEFF},
        {0xFFF9, 0xFFFB},   {0xFFFE, 0xFFFF},   {0xE0001, 0xE0001}, {0xE0020, 0xE007F}, {0xF0000, 0x10FFFF},
    };
    for (size_t i = 0; i < sizeof ranges / sizeof ranges[0]; i++)
        if (c >= ranges[i][0] && c <= ranges[i][1]) return 1;
    return 0;
}

/* Python's repr() of a str given as n bytes of UTF-8: quoted, with \\, \n, \x00, \u2028 ... escapes. */
static void text_repr_str(Text *m, const char *s, size_t n) {
    int single = memchr(s, '\'', n) != NULL, dbl = memchr(s, '"', n) != NULL;
    char quote = single && !dbl ? '"' : '\'';
    text_put(m, &quote, 1);
    for (size_t i = 0; i < n;) {
        unsigned char c = (unsigned char)s[i];
        size_t k = 1;
        if (c == '\\' || c == (unsigned char)quote) {
            text_put(m, "\\", 1);
            text_put(m, s + i, 1);
        } else if (c == '\t' || c == '\n' || c == '\r') {
            text_put(m, c == '\t' ? "\\t" : c == '\n' ? "\\n" : "\\r", 2);
        } else if (c < 0x20 || c == 0x7F) {
            text_printf(m, "\\x%02x", c);
        } else if (c < 0x80) {
            text_put(m, s + i, 1);
        } else {
            unsigned long cp = utf8_char(s + i, n - i, &k);
            if (!non_printable(cp))
                text_put(m, s + i, k);
            else if (cp < 0x100)
                text_printf(m, "\\x%02lx", cp);
            else if (cp < 0x10000)
                text_printf(m, "\\u%04lx", cp);
            else
                text_printf(m, "\\U%08lx", cp);
        }
        i += k;
    }
    text_put(m, &quote, 1);
}

/* ---- the terms (terms.py) ------------------------------------------------------------------------ */

/* DisturbanceSource.default_params: the declared starts. */
void disturbance_default_params(DisturbanceParams *p) {
    memset(p, 0, sizeof *p);
    p->pulse_duration = 1.0;
    p->weight_g = 9.81;
    p->hand_off = DISTURBANCE_NEVER;
    p->wall_normal[2] = 1.0;
    p->table_file = "";
    p->moment_off = DISTURBANCE_NEVER;
}

static int any3(const double x[3]) { return x[0] != 0.0 || x[1] != 0.0 || x[2] != 0.0; }

/* Python's str.isspace() for the character at s: its length in bytes, 0 if it is not whitespace.
 * ascii_separators: also \x1c-\x1f (str.isspace and str.strip; float() strips only " \t\n\v\f\r"). */
static size_t space_at(const char *s, size_t n, int ascii_separators) {
    unsigned char c = (unsigned char)s[0];
    if (c < 0x80) {
        return c == ' ' || (c >= '\t' && c <= '\r') || (ascii_separators && c >= 0x1C && c <= 0x1F);
    }
    size_t k;
    unsigned long cp = utf8_char(s, n, &k);
    int space = cp == 0x85 || cp == 0xA0 || cp == 0x1680 || (cp >= 0x2000 && cp <= 0x200A) || cp == 0x2028 ||
                cp == 0x2029 || cp == 0x202F || cp == 0x205F || cp == 0x3000;
    return space ? k : 0;
}

/* The span [*a, *b) of s stripped of whitespace at both ends (str.strip, or float()'s). */
static void strip(const char *s, size_t *a, size_t *b, int ascii_separators) {
    size_t k;
    while (*a < *b && (k = space_at(s + *a, *b - *a, ascii_separators)) > 0) *a += k;
    while (*a < *b) {
        size_t c = *b - 1;
        while (c > *a && ((unsigned char)s[c] & 0xC0) == 0x80) c--; /* the last character's first byte */
        if (space_at(s + c, *b - c, ascii_separators) != *b - c) break;
        *b = c;
    }
}

/* float(s) of Python for the n bytes at s: 1 and *out when s is a float literal (surrounding
 * whitespace, underscores between digits, inf, infinity, nan in any case), 0 otherwise.
 * scratch: at least n + 16 bytes. Not taken: non-ASCII decimal digits (Python accepts them). */
static int py_float(const char *s, size_t n, char *scratch, double *out) {
    size_t a = 0, b = n, j = 0;
    strip(s, &a, &b, 0);
    if (a == b) return 0;
    int negative = s[a] == '-';
    if (s[a] == '+' || s[a] == '-') a++;
    char word[9] = {0}; /* inf, infinity or nan, in any case */
    for (size_t i = 0; i < b - a && i < 8; i++) word[i] = (char)(s[a + i] >= 'A' && s[a + i] <= 'Z' ? s[a + i] + 32 : s[a + i]);
    if (b - a == 3 && !strcmp(word, "nan")) {
        *out = NAN;
        return 1;
    }
    if ((b - a == 3 && !strcmp(word, "inf")) || (b - a == 8 && !strcmp(word, "infinity"))) {
        *out = negative ? -INFINITY : INFINITY;
        return 1;
    }
    /* number ::= [digitpart] "." digitpart | digitpart ["."];  digitpart ::= digit (["_"] digit)* */
    const char *point = localeconv()->decimal_point; /* strtod reads the locale's */
    size_t p = a, counts[3] = {0, 0, 0};
    if (negative) scratch[j++] = '-';
    for (int part = 0; part < 3; part++) { /* integer digits, fraction digits, exponent digits */
        if (part == 1) {
            if (p < b && s[p] == '.') {
                for (const char *c = point; *c && c < point + 8; c++) scratch[j++] = *c;
                p++;
            } else {
                continue;
            }
        } else if (part == 2) {
            if (counts[0] + counts[1] == 0) return 0;
            if (p < b && (s[p] == 'e' || s[p] == 'E')) {
                scratch[j++] = 'e';
                p++;
                if (p < b && (s[p] == '+' || s[p] == '-')) scratch[j++] = s[p++];
            } else {
                break;
            }
        }
        while (p < b) {
            if (s[p] >= '0' && s[p] <= '9') {
                scratch[j++] = s[p++];
                counts[part]++;
            } else if (s[p] == '_' && counts[part] > 0 && p + 1 < b && s[p + 1] >= '0' && s[p + 1] <= '9') {
                p++;
            } else {
                break;
            }
        }
        if (part == 2 && counts[2] == 0) return 0;
    }
    if (p != b || counts[0] + counts[1] == 0) return 0;
    scratch[j] = '\0';
    *out = strtod(scratch, NULL); /* correctly rounded (glibc), as Python's; overflow gives inf */
    return 1;
}

/* ---- the CSV file (load_force_table) ------------------------------------------------------------ */

/* Python's UTF-8 decoder: 1 when valid, else 0 with the UnicodeDecodeError's message appended. */
static int utf8_valid(const unsigned char *s, size_t n, Text *m) {
    size_t i = 0;
    while (i < n) {
        unsigned c = s[i];
        size_t need = 0, end = 0;
        unsigned lo = 0x80, hi = 0xBF;
        const char *reason = NULL;
        if (c < 0x80) {
            i++;
            continue;
        } else if (c >= 0xC2 && c <= 0xDF) {
            need = 1;
        } else if (c >= 0xE0 && c <= 0xEF) {
            need = 2;
            lo = c == 0xE0 ? 0xA0 : 0x80; /* no overlong form */
            hi = c == 0xED ? 0x9F : 0xBF; /* no surrogate */
        } else if (c >= 0xF0 && c <= 0xF4) {
            need = 3;
            lo = c == 0xF0 ? 0x90 : 0x80;
            hi = c == 0xF4 ? 0x8F : 0xBF; /* <= U+10FFFF */
        } else {
            reason = "invalid start byte";
            end = i + 1;
        }
        for (size_t k = 1; !reason && k <= need; k++) {
            if (i + k >= n) {
                reason = "unexpected end of data";
                end = n;
            } else if (s[i + k] < (k == 1 ? lo : 0x80) || s[i + k] > (k == 1 ? hi : 0xBF)) {
                reason = "invalid continuation byte";
                end = i + k;
            }
        }
        if (reason) {
            if (end == i + 1)
                text_printf(m, "'utf-8' codec can't decode byte 0x%02x in position %lu: %s", c, (unsigned long)i,
                            reason);
            else
                text_printf(m, "'utf-8' codec can't decode bytes in position %lu-%lu: %s", (unsigned long)i,
                            (unsigned long)(end - 1), reason);
            return 0;
        }
        i += need + 1;
    }
    return 1;
}

/* str(pathlib.PurePosixPath(path)): repeated and trailing '/' and '.' parts dropped ('' is '.';
 * exactly two leading slashes kept). out: strlen(path) + 3 bytes. */
static void posix_path(const char *path, char *out) {
    size_t j = 0, i = 0, n = strlen(path);
    if (n >= 2 && path[0] == '/' && path[1] == '/' && (n == 2 || path[2] != '/')) {
        out[j++] = '/';
        out[j++] = '/';
    } else if (n >= 1 && path[0] == '/') {
        out[j++] = '/';
    }
    size_t root = j;
    while (i < n) {
        while (i < n && path[i] == '/') i++;
        size_t start = i;
        while (i < n && path[i] != '/') i++;
        size_t len = i - start;
        if (len == 0 || (len == 1 && path[start] == '.')) continue;
        if (j > root) out[j++] = '/';
        memcpy(out + j, path + start, len);
        j += len;
    }
    if (j == 0) out[j++] = '.';
    out[j] = '\0';
}

/* The refusal "table_file '<path>': <problem>" begun (the problem is appended by the caller). */
static void where(Text *m, const char *path) {
    text_put(m, "table_file ", 11);
    text_repr_str(m, path, strlen(path));
}

/* Path.is_file() and Path.read_text(): the whole file into a malloc'd *text (freed by the caller). */
static NativeStatus read_file(const char *path, char **text, size_t *len, Text *m) {
    errno = 0;
    FILE *f = fopen(path, "rb");
    int err = errno;
    size_t n = 0, cap = 0;
    char *buf = NULL;
    if (f) {
        for (;;) {
            if (n == cap) {
                size_t more = cap ? 2 * cap : 65536;
                char *grown = realloc(buf, more + 2);
                if (!grown) {
                    err = ENOMEM;
                    break;
                }
                buf = grown;
                cap = more;
            }
            size_t got = fread(buf + n, 1, cap - n, f);
            n += got;
            if (n > (size_t)DISTURBANCE_TABLE_MAX_BYTES) break;
            if (got == 0) {
                err = ferror(f) ? (errno ? errno : EIO) : 0;
                break;
            }
        }
        fclose(f);
    }
    if (f && !err && n <= (size_t)DISTURBANCE_TABLE_MAX_BYTES) {
        *text = buf;
        *len = n;
        return NATIVE_OK;
    }
    free(buf);
    where(m, path);
    if (f && !err) {
        text_printf(m, ": larger than %ld bytes, the most a standalone FMU reads (DISTURBANCE_TABLE_MAX_BYTES)",
                    (long)DISTURBANCE_TABLE_MAX_BYTES);
        return NATIVE_REFUSED;
    }
    int missing = err == ENOENT;
#ifdef ENOTDIR
    missing = missing || err == ENOTDIR;
#endif
#ifdef EISDIR
    missing = missing || err == EISDIR; /* a folder: not a file (fopen opens one on Linux, fread fails) */
#endif
    if (missing) {
        text_put(m, ": file does not exist", 21);
    } else { /* OSError's str: "[Errno 13] Permission denied: '<path>'" */
        text_printf(m, ": cannot be read: [Errno %d] %s: ", err, strerror(err));
        text_repr_str(m, path, strlen(path));
    }
    return NATIVE_REFUSED;
}

/* One record of csv.reader (dialect "excel": ',' delimiter, '"' quote, "" a literal quote, strict
 * off) over the lines of str.splitlines(). The record's fields are joined by ',' in row (the text
 * of the numpy messages, ','.join(fields)). */
typedef struct {
    const char *text;
    size_t len, pos;   /* the file and the start of its next line */
    char *row;         /* the fields joined by ',' (scratch of len + 16 bytes) */
    size_t row_len;
    size_t nfields;    /* how many fields */
    size_t start[4], size[4]; /* the first four fields in row */
    size_t field_start;
    long field_chars;  /* characters in the current field (csv's field_len) */
    int blank;         /* every field is whitespace ("".join(fields).strip() == "") */
} Csv;

enum { START_RECORD, START_FIELD, IN_FIELD, IN_QUOTED_FIELD, QUOTE_IN_QUOTED_FIELD };

/* str.splitlines() (after read_text's universal newlines): the next line [*line, *line + *n), 0 at the end. */
static int next_line(Csv *r, const char **line, size_t *n) {
    const unsigned char *s = (const unsigned char *)r->text;
    size_t i = r->pos, len = r->len;
    if (i >= len) return 0;
    *line = r->text + i;
    while (i < len) {
        unsigned c = s[i];
        size_t k = 0; /* the line break's bytes */
        if (c == '\r')
            k = i + 1 < len && s[i + 1] == '\n' ? 2 : 1;
        else if (c == '\n' || c == '\v' || c == '\f' || c == 0x1C || c == 0x1D || c == 0x1E)
            k = 1;
        else if (c == 0xC2 && i + 1 < len && s[i + 1] == 0x85) /* U+0085 */
            k = 2;
        else if (c == 0xE2 && i + 2 < len && s[i + 1] == 0x80 && (s[i + 2] == 0xA8 || s[i + 2] == 0xA9))
            k = 3; /* U+2028, U+2029 */
        if (k) {
            *n = i - r->pos;
            r->pos = i + k;
            return 1;
        }
        i++;
    }
    *n = len - r->pos;
    r->pos = len;
    return 1;
}

/* csv's parse_add_char: 0 when the field grows beyond the field size limit. */
static int add_char(Csv *r, char c) {
    if (((unsigned char)c & 0xC0) != 0x80) { /* a character's first byte */
        if (r->field_chars >= DISTURBANCE_CSV_FIELD_LIMIT) return 0;
        r->field_chars++;
    }
    r->row[r->row_len++] = c;
    return 1;
}

/* csv's parse_save_field. */
static void save_field(Csv *r) {
    size_t a = r->field_start, b = r->row_len;
    if (r->nfields < 4) {
        r->start[r->nfields] = a;
        r->size[r->nfields] = b - a;
    }
    strip(r->row, &a, &b, 1);
    if (a != b) r->blank = 0;
    r->nfields++;
    r->row[r->row_len++] = ',';
    r->field_start = r->row_len;
    r->field_chars = 0;
}

/* csv.reader's next record (Reader_iternext, parse_process_char): 1 a record, 0 the end, -1 a field
 * beyond the size limit. */
static int next_record(Csv *r) {
    int state = START_RECORD;
    r->row_len = r->nfields = r->field_start = 0;
    r->field_chars = 0;
    r->blank = 1;
    do {
        const char *line;
        size_t n;
        if (!next_line(r, &line, &n)) {
            if (r->field_chars != 0 || state == IN_QUOTED_FIELD) {
                save_field(r);
                return 1;
            }
            return 0;
        }
        for (size_t i = 0; i <= n; i++) {
            int eol = i == n;
            char c = eol ? '\0' : line[i];
            switch (state) {
            case START_RECORD:
                if (eol) break; /* an empty line: the record [] */
                state = START_FIELD;
                /* fall through */
            case START_FIELD:
                if (eol) {
                    save_field(r);
                    state = START_RECORD;
                } else if (c == '"') {
                    state = IN_QUOTED_FIELD;
                } else if (c == ',') {
                    save_field(r);
                } else {
                    if (!add_char(r, c)) return -1;
                    state = IN_FIELD;
                }
                break;
            case IN_FIELD:
                if (eol || c == ',') {
                    save_field(r);
                    state = eol ? START_RECORD : START_FIELD;
                } else if (!add_char(r, c)) {
                    return -1;
                }
                break;
            case IN_QUOTED_FIELD: /* the line's end is dropped: the field goes on on the next line */
                if (eol) break;
                if (c == '"')
                    state = QUOTE_IN_QUOTED_FIELD;
                else if (!add_char(r, c))
                    return -1;
                break;
            default: /* QUOTE_IN_QUOTED_FIELD */
                if (eol || c == ',') {
                    save_field(r);
                    state = eol ? START_RECORD : START_FIELD;
                } else {
                    if (!add_char(r, c)) return -1;
                    state = c == '"' ? IN_QUOTED_FIELD : IN_FIELD;
                }
                break;
            }
        }
    } while (state != START_RECORD);
    return 1;
}

/* load_force_table's loop over the text (valid UTF-8): the rows into table (NULL: only the checks). */
static NativeStatus parse_table(const char *path, const char *text, size_t len, char *scratch, char *number,
                                DisturbanceTable *table, Text *m) {
    Csv r = {0};
    r.text = text;
    r.len = len;
    r.row = scratch;
    int first = 1, rows = 0;
    double last = 0.0;
    for (long line = 1;; line++) {
        int got = next_record(&r);
        if (got == 0) break;
        if (got < 0) {
            where(m, path);
            text_printf(m, ", line %ld: field larger than field limit (%ld)", line, DISTURBANCE_CSV_FIELD_LIMIT);
            return NATIVE_REFUSED;
        }
        size_t joined = r.row_len ? r.row_len - 1 : 0; /* ','.join(fields) */
        if (r.nfields == 0 || r.blank) continue;
        size_t a = r.start[0], b = a + r.size[0];
        strip(r.row, &a, &b, 1);
        if (a < b && r.row[a] == '#') continue; /* a comment */
        if (r.nfields != 4) {
            where(m, path);
            text_printf(m, ", line %ld: expected 4 columns t,Fx,Fy,Fz, got %lu", line, (unsigned long)r.nfields);
            return NATIVE_REFUSED;
        }
        double v[4];
        int numbers = 1;
        for (int k = 0; k < 4 && numbers; k++) numbers = py_float(r.row + r.start[k], r.size[k], number, &v[k]);
        if (!numbers) {
            if (first) { /* a header row */
                first = 0;
                continue;
            }
            where(m, path);
            text_printf(m, ", line %ld: not a number in ", line);
            text_repr_str(m, r.row, joined);
            return NATIVE_REFUSED;
        }
        first = 0;
        if (!(isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]) && isfinite(v[3]))) {
            where(m, path);
            text_printf(m, ", line %ld: non-finite value in ", line);
            text_repr_str(m, r.row, joined);
            return NATIVE_REFUSED;
        }
        if (rows > 0 && !(v[0] > last)) {
            where(m, path);
            text_printf(m, ", line %ld: time ", line);
            text_repr_double(m, v[0]);
            text_put(m, " is not greater than the previous time ", 39);
            text_repr_double(m, last);
            text_put(m, " (time must be strictly increasing)", 35);
            return NATIVE_REFUSED;
        }
        if (table && rows < DISTURBANCE_TABLE_MAX_ROWS) {
            table->t[rows] = v[0];
            table->fx[rows] = v[1];
            table->fy[rows] = v[2];
            table->fz[rows] = v[3];
        }
        last = v[0];
        if (rows < DISTURBANCE_TABLE_MAX_ROWS + 1) rows++; /* past the maximum: still checked, not stored */
    }
    if (rows == 0) {
        where(m, path);
        text_put(m, ": no data rows", 14);
        return NATIVE_REFUSED;
    }
    if (rows > DISTURBANCE_TABLE_MAX_ROWS) {
        where(m, path);
        text_printf(m, ": more than %d data rows, the most a standalone FMU holds (DISTURBANCE_TABLE_MAX_ROWS)",
                    DISTURBANCE_TABLE_MAX_ROWS);
        return NATIVE_REFUSED;
    }
    if (table) { /* ForceTable.__init__: 1 / np.diff(t) */
        table->rows = rows;
        for (int i = 0; i + 1 < rows; i++) table->inv_dt[i] = 1.0 / (table->t[i + 1] - table->t[i]);
    }
    return NATIVE_OK;
}

/* A force table file read and checked (load_force_table), kept until its rows are stored. */
typedef struct {
    char *path;    /* str(Path(path)) */
    char *text;    /* the file */
    size_t len;
    char *scratch; /* a record's joined fields [0, len + 16), a field's number [len + 16, 2 len + 32) */
} TableFile;

static void table_file_free(TableFile *f) {
    free(f->scratch);
    free(f->text);
    free(f->path);
}

/* load_force_table's checks: read the file, decode it, parse every row (nothing stored). */
static NativeStatus table_file_check(TableFile *f, const char *given, Text *m) {
    memset(f, 0, sizeof *f);
    f->path = malloc(strlen(given) + 3);
    if (!f->path) return native_refuse(m->s, m->cap, NATIVE_REFUSED, "table_file: out of memory");
    posix_path(given, f->path);
    NativeStatus status = read_file(f->path, &f->text, &f->len, m);
    if (status == NATIVE_OK && !utf8_valid((const unsigned char *)f->text, f->len, &(Text){0})) {
        where(m, f->path);
        text_put(m, ": cannot be read: ", 18);
        utf8_valid((const unsigned char *)f->text, f->len, m);
        status = NATIVE_REFUSED;
    }
    if (status == NATIVE_OK && !(f->scratch = malloc(2 * f->len + 32))) {
        where(m, f->path);
        text_put(m, ": cannot be read: out of memory", 31);
        status = NATIVE_REFUSED;
    }
    if (status == NATIVE_OK) status = parse_table(f->path, f->text, f->len, f->scratch, f->scratch + f->len + 16, NULL, m);
    if (status != NATIVE_OK) table_file_free(f);
    return status;
}

/* The checked file's rows into table (ForceTable.__init__); frees the file. */
static void table_file_store(TableFile *f, DisturbanceTable *table) {
    parse_table(f->path, f->text, f->len, f->scratch, f->scratch + f->len + 16, table, &(Text){0});
    table_file_free(f);
}

NativeStatus disturbance_load_force_table(DisturbanceTable *table, const char *path, char *why, size_t why_size) {
    Text m = {why, why_size, 0};
    if (why_size) why[0] = '\0';
    TableFile file;
    if (table_file_check(&file, path, &m) != NATIVE_OK) return NATIVE_REFUSED;
    table_file_store(&file, table);
    return NATIVE_OK;
}

/* Whether the table_file parameter is set: str(table).strip() != "". */
static int table_given(const char *path) {
    if (!path) return 0;
    size_t a = 0, b = strlen(path);
    strip(path, &a, &b, 1);
    return a < b;
}

/* DisturbanceSource.__init__: the terms' checks, then their constants (Sinusoid, HalfSinePulse,
 * SwitchedWeight, HoldingHand, Wall, ForceTable, SwitchedMoment __init__). */
NativeStatus disturbance_init(Disturbance *d, const DisturbanceParams *p, char *why, size_t why_size) {
    Text m = {why, why_size, 0};
    if (why_size) why[0] = '\0';
    if (!(p->hand_off > p->hand_on)) { /* HoldingHand */
        text_put(&m, "hand_off must be > hand_on = ", 29);
        text_repr_double(&m, p->hand_on);
        text_put(&m, ", got ", 6);
        text_repr_double(&m, p->hand_off);
        return NATIVE_REFUSED;
    }
    const double *nw = p->wall_normal; /* Wall: norm = np.linalg.norm(normal) */
    double norm = sqrt(nw[0] * nw[0] + nw[1] * nw[1] + nw[2] * nw[2]);
    int wall_on = p->wall_stiffness > 0.0;
    if (norm == 0.0) {
        if (wall_on) {
            text_put(&m, "wall_normal must be a non-zero vector, got ", 43);
            text_repr_list(&m, nw, 3);
            return NATIVE_REFUSED;
        }
        norm = 1.0;
    }
    TableFile file;
    int table_on = table_given(p->table_file);
    if (table_on && table_file_check(&file, p->table_file, &m) != NATIVE_OK) return NATIVE_REFUSED;
    if (!(p->moment_off > p->moment_on)) { /* SwitchedMoment */
        if (table_on) table_file_free(&file);
        text_put(&m, "moment_off must be > moment_on = ", 33);
        text_repr_double(&m, p->moment_on);
        text_put(&m, ", got ", 6);
        text_repr_double(&m, p->moment_off);
        return NATIVE_REFUSED;
    }
    /* every check passed: fill *d */
    if (table_on)
        table_file_store(&file, &d->table);
    else
        d->table.rows = 0;
    DisturbanceSinusoid *s = &d->sinusoid;
    s->oscillates = any3(p->sine_A);
    s->on = s->oscillates || any3(p->sine_F0);
    s->omega = p->sine_omega;
    s->phi = p->sine_phi;
    DisturbancePulse *pulse = &d->pulse;
    pulse->on = any3(p->pulse_F);
    pulse->start = p->pulse_on;
    pulse->end = p->pulse_on + p->pulse_duration;
    pulse->rate = PI / p->pulse_duration;
    d->weight.fz = -p->weight_mass * p->weight_g;
    d->weight.on = d->weight.fz != 0.0;
    d->weight.t_on = p->weight_on;
    d->hand.on = p->hand_stiffness > 0.0 || p->hand_damping > 0.0;
    d->hand.K = p->hand_stiffness;
    d->hand.D = p->hand_damping;
    d->hand.t_on = p->hand_on;
    d->hand.t_off = p->hand_off;
    DisturbanceWall *w = &d->wall;
    w->on = wall_on;
    w->K = p->wall_stiffness;
    w->D = p->wall_damping;
    d->moment.on = any3(p->moment_M0);
    d->moment.t_on = p->moment_on;
    d->moment.t_off = p->moment_off;
    for (int r = 0; r < 3; r++) {
        s->F0[r] = p->sine_F0[r];
        s->A[r] = p->sine_A[r];
        pulse->peak[r] = p->pulse_F[r];
        w->n[r] = nw[r] / norm; /* normal / norm */
        d->moment.M0[r] = p->moment_M0[r];
    }
    w->pn = p->wall_point[0] * w->n[0] + p->wall_point[1] * w->n[1] + p->wall_point[2] * w->n[2]; /* p_w . n */
    return NATIVE_OK;
}

void disturbance_reset(DisturbanceState *state) { memset(state, 0, sizeof *state); }

/* HoldingHand.observe: latch p_grab = p at the first t >= t_on; release the latch at t < t_on. */
static void hand_observe(const DisturbanceHand *hand, DisturbanceState *s, double t, const double u[6]) {
    if (t >= hand->t_on) {
        if (!s->latched) {
            s->grab[0] = u[0];
            s->grab[1] = u[1];
            s->grab[2] = u[2];
            s->latched = 1;
        }
    } else if (s->latched) {
        s->latched = 0;
    }
}

/* ForceTable.add: f += F(t), linear between the rows, the first and last rows held outside. */
static void table_add(const DisturbanceTable *tab, DisturbanceState *s, double t, double f[3]) {
    const double *ts = tab->t;
    int last = tab->rows - 1, i;
    double w;
    if (t <= ts[0]) {
        i = 0;
        w = 0.0;
    } else if (t >= ts[last]) {
        i = last;
        w = 0.0;
    } else {
        i = s->segment;
        if (i < 0 || i >= last || !(ts[i] <= t && t < ts[i + 1])) { /* bisect_right(ts, t) - 1 */
            int lo = 0, hi = tab->rows;
            while (lo < hi) {
                int mid = lo + (hi - lo) / 2;
                if (t < ts[mid])
                    hi = mid;
                else
                    lo = mid + 1;
            }
            i = lo - 1;
            s->segment = i;
        }
        w = (t - ts[i]) * tab->inv_dt[i];
    }
    if (w == 0.0) {
        f[0] += tab->fx[i];
        f[1] += tab->fy[i];
        f[2] += tab->fz[i];
    } else {
        f[0] += tab->fx[i] + w * (tab->fx[i + 1] - tab->fx[i]);
        f[1] += tab->fy[i] + w * (tab->fy[i + 1] - tab->fy[i]);
        f[2] += tab->fz[i] + w * (tab->fz[i + 1] - tab->fz[i]);
    }
}

/* DisturbanceSource._readable_outputs: the enabled terms' add, in order. */
void disturbance_outputs(const Disturbance *d, DisturbanceState *state, double t, const double u[6], double y[6]) {
    double f[3] = {0.0, 0.0, 0.0};
    const double *p = u, *v = u + 3;
    const DisturbanceSinusoid *s = &d->sinusoid;
    if (s->on) { /* Sinusoid.add: F0 + A sin(omega t + phi) (Fig. 2) */
        if (s->oscillates) {
            double sn = sin(s->omega * t + s->phi);
            for (int r = 0; r < 3; r++) f[r] += s->F0[r] + s->A[r] * sn;
        } else {
            for (int r = 0; r < 3; r++) f[r] += s->F0[r];
        }
    }
    const DisturbancePulse *pulse = &d->pulse;
    if (pulse->on && pulse->start <= t && t < pulse->end) { /* HalfSinePulse.add: F sin(pi (t - t0) / T) (Figs. 6, 13) */
        double sn = sin(pulse->rate * (t - pulse->start));
        for (int r = 0; r < 3; r++) f[r] += pulse->peak[r] * sn;
    }
    if (d->weight.on && t >= d->weight.t_on) f[2] += d->weight.fz; /* SwitchedWeight.add: -m g (Fig. 11) */
    const DisturbanceHand *hand = &d->hand;
    if (hand->on) { /* HoldingHand.add: -K (p - p_grab) - D v (Figs. 11-12) */
        hand_observe(hand, state, t, u);
        if (hand->t_on <= t && t < hand->t_off) {
            for (int r = 0; r < 3; r++) f[r] -= hand->K * (p[r] - state->grab[r]) + hand->D * v[r];
        }
    }
    const DisturbanceWall *w = &d->wall;
    if (w->on) { /* Wall.add: d = p_w.n - p.n, F = max(K d - D v.n, 0) n while d > 0 */
        double depth = w->pn - (p[0] * w->n[0] + p[1] * w->n[1] + p[2] * w->n[2]);
        if (depth > 0.0) {
            double push = w->K * depth - w->D * (v[0] * w->n[0] + v[1] * w->n[1] + v[2] * w->n[2]);
            if (push > 0.0) {
                for (int r = 0; r < 3; r++) f[r] += push * w->n[r];
            }
        }
    }
    if (d->table.rows > 0) table_add(&d->table, state, t, f);
    y[0] = f[0];
    y[1] = f[1];
    y[2] = f[2];
    const DisturbanceMoment *mo = &d->moment; /* SwitchedMoment.add: M0 for moment_on <= t < moment_off */
    int moment = mo->on && mo->t_on <= t && t < mo->t_off;
    for (int r = 0; r < 3; r++) y[3 + r] = moment ? 0.0 + mo->M0[r] : 0.0;
}

/* DisturbanceSource.step: the hand's latch observes (t, p). */
void disturbance_step(const Disturbance *d, DisturbanceState *state, double t, double h, const double u[6]) {
    (void)h;
    if (d->hand.on) hand_observe(&d->hand, state, t, u);
}

/* DisturbanceSource.get_state / HoldingHand.get_state. */
void disturbance_get_state(const DisturbanceState *state, double values[4]) {
    values[0] = state->latched ? 1.0 : 0.0;
    values[1] = state->grab[0];
    values[2] = state->grab[1];
    values[3] = state->grab[2];
}

/* DisturbanceSource.set_state / HoldingHand.set_state: checks.finite_vector("hand state", state, 4),
 * then the flag. */
NativeStatus disturbance_set_state(DisturbanceState *state, const double *values, size_t n, char *why,
                                   size_t why_size) {
    Text m = {why, why_size, 0};
    if (why_size) why[0] = '\0';
    if (n != 4) {
        text_printf(&m, "hand state must have 4 entries, got %lu: ", (unsigned long)n);
        text_repr_list(&m, values, n);
        return NATIVE_REFUSED;
    }
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(values[i])) {
            text_put(&m, "hand state must be finite, got ", 31);
            text_repr_list(&m, values, n);
            return NATIVE_REFUSED;
        }
    }
    if (values[0] != 0.0 && values[0] != 1.0) {
        text_put(&m, "hand state latched flag must be 0 or 1, got ", 44);
        text_repr_double(&m, values[0]);
        return NATIVE_REFUSED;
    }
    state->latched = values[0] == 1.0;
    for (int r = 0; r < 3; r++) state->grab[r] = values[1 + r];
    return NATIVE_OK;
}
