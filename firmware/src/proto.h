/* Wire format of the pump-driver link (docs/protocol.md): framing, CRC, tokens, numbers.
 * Plain C99, no allocation, no hardware: builds for the AVR and for the host. */
#ifndef PROTO_H
#define PROTO_H
#include <stdint.h>

#define PROTO_VERSION 2     /* the newest version this firmware speaks (BOOT, HELLO) */
#define PROTO_VERSION_MIN 1 /* the oldest it still speaks */
#define PROTO_TARGETS 2     /* the version that added INFLATE and the telemetry's target field */
#define PROTO_MAX_LINE 80 /* '$' through the last CRC digit; line end not counted */
#define PROTO_MAX_TOKENS 8

/* Error codes carried in "ERR <code>" replies. */
enum proto_err {
    PROTO_OK = 0,
    PROTO_E_CRC,
    PROTO_E_SYNTAX,
    PROTO_E_UNKNOWN,
    PROTO_E_RANGE,
    PROTO_E_STATE,
    PROTO_E_VERSION
};
const char *proto_err_name(uint8_t err);

uint16_t proto_crc16(const char *data, uint8_t len); /* CRC-16/CCITT-FALSE */

/* Byte-stream assembler: turns a byte stream into candidate lines. */
enum fr_event {
    FR_NONE = 0,  /* nothing complete yet */
    FR_LINE,      /* buf[0..len) holds '$'...CRC digits */
    FR_GARBAGE,   /* a byte outside any frame was dropped */
    FR_RESYNC,    /* '$' inside a frame: the partial frame was dropped, a new one started */
    FR_OVERLONG   /* a frame longer than PROTO_MAX_LINE was dropped at its line end */
};
struct fr_asm {
    char buf[PROTO_MAX_LINE + 1];
    uint8_t len;
    uint8_t state;
};
void fr_init(struct fr_asm *a);
enum fr_event fr_push(struct fr_asm *a, uint8_t c);

/* Checks a complete line ('$'...CRC digits). On success points *body at the text between
 * '$' and '*' (not NUL-terminated) and returns PROTO_OK; else PROTO_E_SYNTAX or PROTO_E_CRC. */
uint8_t fr_check(const char *line, uint8_t len, const char **body, uint8_t *blen);

/* Splits a body into tokens separated by single spaces. Copies into out (NUL-separated).
 * Returns the token count, or -1 on empty tokens, too many tokens or non-printable bytes. */
struct tokens {
    char text[PROTO_MAX_LINE + 1];
    const char *tok[PROTO_MAX_TOKENS];
    uint8_t n;
};
int8_t tok_split(struct tokens *t, const char *body, uint8_t blen);

/* Parses an unsigned decimal token (1..5 digits, no sign) into *v. PROTO_OK, PROTO_E_SYNTAX
 * (not digits) or PROTO_E_RANGE (above max). */
uint8_t parse_u16(const char *s, uint16_t max, uint16_t *v);

/* Line writer: builds "$<body>*XXXX\n" in place. */
struct line_out {
    char buf[PROTO_MAX_LINE + 8];
    uint8_t len;
    uint8_t overflow;
};
void lo_begin(struct line_out *o);
void lo_str(struct line_out *o, const char *s);        /* appends s; a space first unless at start */
void lo_u32(struct line_out *o, uint32_t v);
void lo_i32(struct line_out *o, int32_t v);
void lo_hex8(struct line_out *o, uint8_t v);
uint8_t lo_end(struct line_out *o); /* appends CRC and '\n'; returns total length or 0 on overflow */
#endif
