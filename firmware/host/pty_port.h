/* A pseudo-terminal standing in for the board's USB serial port. The slave side is
 * reachable through a symlink; "unplugging" closes the pair and removes the link. */
#ifndef PTY_PORT_H
#define PTY_PORT_H
#include <stddef.h>
#include <sys/types.h>

struct pty_port {
    int master;          /* -1 while unplugged */
    char slave[128];
    const char *link;    /* symlink path, or NULL */
    int connected;       /* a host has the slave open */
};

int pty_plug(struct pty_port *p, const char *link); /* 0 on success */
void pty_unplug(struct pty_port *p);
/* Updates p->connected; returns +1 on a host opening the port, -1 on it closing, else 0. */
int pty_poll_change(struct pty_port *p);
ssize_t pty_read(struct pty_port *p, void *buf, size_t n); /* non-blocking; 0 if nothing */
void pty_write(struct pty_port *p, const void *buf, size_t n); /* drops when no host */
#endif
