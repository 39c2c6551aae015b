#define _XOPEN_SOURCE 700
#define _DEFAULT_SOURCE
#include "pty_port.h"
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

int pty_plug(struct pty_port *p, const char *link)
{
    p->link = link;
    p->connected = 0;
    p->master = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (p->master < 0 || grantpt(p->master) || unlockpt(p->master))
        return -1;
    snprintf(p->slave, sizeof p->slave, "%s", ptsname(p->master));
    /* Raw mode on the slave side, before any host opens it: no echo, no translation. */
    int s = open(p->slave, O_RDWR | O_NOCTTY);
    if (s < 0)
        return -1;
    struct termios t;
    tcgetattr(s, &t);
    cfmakeraw(&t);
    cfsetispeed(&t, B115200);
    cfsetospeed(&t, B115200);
    tcsetattr(s, TCSANOW, &t);
    close(s);
    if (link) {
        char tmp[512];
        snprintf(tmp, sizeof tmp, "%s.%d.tmp", link, (int)getpid());
        unlink(tmp);
        if (symlink(p->slave, tmp) || rename(tmp, link))
            return -1;
    }
    return 0;
}

void pty_unplug(struct pty_port *p)
{
    if (p->link)
        unlink(p->link);
    if (p->master >= 0)
        close(p->master);
    p->master = -1;
    p->connected = 0;
}

int pty_poll_change(struct pty_port *p)
{
    if (p->master < 0)
        return 0;
    struct pollfd pf = {p->master, POLLIN, 0};
    poll(&pf, 1, 0);
    int now = !(pf.revents & POLLHUP);
    int change = now - p->connected;
    p->connected = now;
    return change;
}

ssize_t pty_read(struct pty_port *p, void *buf, size_t n)
{
    if (p->master < 0 || !p->connected)
        return 0;
    ssize_t r = read(p->master, buf, n);
    return r > 0 ? r : 0;
}

void pty_write(struct pty_port *p, const void *buf, size_t n)
{
    if (p->master < 0 || !p->connected)
        return;
    ssize_t r = write(p->master, buf, n); /* a full buffer drops the line, as a UART would */
    (void)r;
}
