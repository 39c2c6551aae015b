/* Minimal assertion helpers for the firmware's C tests. */
#ifndef CHECK_H
#define CHECK_H
#include <stdio.h>
#include <string.h>

static int check_failures, check_count, check_line;
static const char *check_file = "";

static inline void check_context(const char *file, int line)
{
    check_file = file;
    check_line = line;
}

#define CHECK(cond)                                                                         \
    do {                                                                                    \
        check_count++;                                                                      \
        if (!(cond)) {                                                                      \
            check_failures++;                                                               \
            fprintf(stderr, "%s:%d (%s:%d): CHECK failed: %s\n", __FILE__, __LINE__,        \
                    check_file, check_line, #cond);                                         \
        }                                                                                   \
    } while (0)

#define CHECK_STR(got, want)                                                                \
    do {                                                                                    \
        const char *g_ = (got), *w_ = (want);                                               \
        check_count++;                                                                      \
        if (!w_ || strcmp(g_, w_)) {                                                        \
            check_failures++;                                                               \
            fprintf(stderr, "%s:%d (%s:%d): got '%s', want '%s'\n", __FILE__, __LINE__,     \
                    check_file, check_line, g_, w_ ? w_ : "(missing)");                     \
        }                                                                                   \
    } while (0)

static inline int check_report(const char *name)
{
    printf("%s: %d checks, %d failed\n", name, check_count, check_failures);
    return check_failures ? 1 : 0;
}
#endif
