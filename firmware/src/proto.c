#include "proto.h"

static const char *const err_names[] = {"OK", "CRC", "SYNTAX", "UNKNOWN", "RANGE", "STATE", "VERSION"};

const char *proto_err_name(uint8_t err)
{
    return err < sizeof err_names / sizeof err_names[0] ? err_names[err] : "?";
}

uint16_t proto_crc16(const char *data, uint8_t len)
{
    uint16_t crc = 0xFFFF;
    for (uint8_t i = 0; i < len; i++) {
        crc ^= (uint16_t)((uint8_t)data[i]) << 8;
        for (uint8_t b = 0; b < 8; b++)
            crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
    return crc;
}

enum { ST_HUNT = 0, ST_FRAME, ST_SKIP };

void fr_init(struct fr_asm *a)
{
    a->len = 0;
    a->state = ST_HUNT;
}

enum fr_event fr_push(struct fr_asm *a, uint8_t c)
{
    if (c == '\r')
        return FR_NONE; /* ignored everywhere; the CRC still covers the body */
    if (c == '$') {
        enum fr_event ev = a->state == ST_HUNT ? FR_NONE : FR_RESYNC;
        a->buf[0] = '$';
        a->len = 1;
        a->state = ST_FRAME;
        return ev;
    }
    switch (a->state) {
    case ST_HUNT:
        return c == '\n' ? FR_NONE : FR_GARBAGE;
    case ST_FRAME:
        if (c == '\n') {
            a->state = ST_HUNT;
            a->buf[a->len] = 0;
            return FR_LINE;
        }
        if (a->len >= PROTO_MAX_LINE) {
            a->state = ST_SKIP;
            return FR_NONE;
        }
        a->buf[a->len++] = (char)c;
        return FR_NONE;
    default: /* ST_SKIP */
        if (c == '\n') {
            a->state = ST_HUNT;
            a->len = 0;
            return FR_OVERLONG;
        }
        return FR_NONE;
    }
}

static int8_t hexval(char c)
{
    if (c >= '0' && c <= '9')
        return (int8_t)(c - '0');
    if (c >= 'A' && c <= 'F')
        return (int8_t)(c - 'A' + 10);
    return -1;
}

uint8_t fr_check(const char *line, uint8_t len, const char **body, uint8_t *blen)
{
    if (len < 7 || line[0] != '$' || line[len - 5] != '*')
        return PROTO_E_SYNTAX;
    uint16_t crc = 0;
    for (uint8_t i = (uint8_t)(len - 4); i < len; i++) {
        int8_t h = hexval(line[i]);
        if (h < 0)
            return PROTO_E_SYNTAX;
        crc = (uint16_t)((crc << 4) | (uint16_t)h);
    }
    *body = line + 1;
    *blen = (uint8_t)(len - 6);
    return proto_crc16(*body, *blen) == crc ? PROTO_OK : PROTO_E_CRC;
}

int8_t tok_split(struct tokens *t, const char *body, uint8_t blen)
{
    t->n = 0;
    uint8_t start = 1;
    for (uint8_t i = 0; i < blen; i++) {
        char c = body[i];
        if (c < 0x20 || c > 0x7E || c == '*')
            return -1;
        if (c == ' ') {
            if (start)
                return -1; /* leading or double space */
            t->text[i] = 0;
            start = 1;
            continue;
        }
        t->text[i] = c;
        if (start) {
            if (t->n >= PROTO_MAX_TOKENS)
                return -1;
            t->tok[t->n++] = &t->text[i];
            start = 0;
        }
    }
    if (blen == 0 || start)
        return -1; /* empty body or trailing space */
    t->text[blen] = 0;
    return (int8_t)t->n;
}

uint8_t parse_u16(const char *s, uint16_t max, uint16_t *v)
{
    uint32_t acc = 0;
    uint8_t n = 0;
    for (; s[n]; n++) {
        if (s[n] < '0' || s[n] > '9' || n >= 5)
            return PROTO_E_SYNTAX;
        acc = acc * 10u + (uint32_t)(s[n] - '0');
    }
    if (n == 0)
        return PROTO_E_SYNTAX;
    if (acc > max)
        return PROTO_E_RANGE;
    *v = (uint16_t)acc;
    return PROTO_OK;
}

static void put(struct line_out *o, char c)
{
    if (o->len < PROTO_MAX_LINE - 5)
        o->buf[o->len++] = c;
    else
        o->overflow = 1;
}

void lo_begin(struct line_out *o)
{
    o->buf[0] = '$';
    o->len = 1;
    o->overflow = 0;
}

static void sep(struct line_out *o)
{
    if (o->len > 1)
        put(o, ' ');
}

void lo_str(struct line_out *o, const char *s)
{
    sep(o);
    while (*s)
        put(o, *s++);
}

static void put_u32(struct line_out *o, uint32_t v)
{
    char d[10];
    uint8_t n = 0;
    do {
        d[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v);
    while (n)
        put(o, d[--n]);
}

void lo_u32(struct line_out *o, uint32_t v)
{
    sep(o);
    put_u32(o, v);
}

void lo_i32(struct line_out *o, int32_t v)
{
    sep(o);
    if (v < 0) {
        put(o, '-');
        put_u32(o, (uint32_t)(-(v + 1)) + 1u);
    } else {
        put_u32(o, (uint32_t)v);
    }
}

static const char hexdig[] = "0123456789ABCDEF";

void lo_hex8(struct line_out *o, uint8_t v)
{
    sep(o);
    put(o, hexdig[v >> 4]);
    put(o, hexdig[v & 15]);
}

uint8_t lo_end(struct line_out *o)
{
    if (o->overflow)
        return 0;
    uint16_t crc = proto_crc16(o->buf + 1, (uint8_t)(o->len - 1));
    o->buf[o->len++] = '*';
    for (int8_t s = 12; s >= 0; s -= 4)
        o->buf[o->len++] = hexdig[(crc >> s) & 15];
    o->buf[o->len++] = '\n';
    o->buf[o->len] = 0;
    return o->len;
}
