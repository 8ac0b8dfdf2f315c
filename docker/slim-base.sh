#!/bin/sh
# Remove from the runtime root what the service never runs (docker/Dockerfile, stage `root`).
#
#   sh docker/slim-base.sh        (as root, in the stage whose / becomes the image)
#
# The runtime stage is a copy of this stage's whole file system (FROM scratch, COPY --from=root),
# so what is deleted here is not in the image at all, base layers included. It removes:
# 1. the files of the Debian packages in DROP: package management (apt, dpkg, debconf, perl,
#    the archive keys and their TLS and crypto libraries), user management (passwd, login, PAM;
#    the service's user is made before this runs), file system and mount tools, tar, diffutils,
#    Kerberos, pip's and setuptools' wheels for ensurepip, lib2to3, distutils. An interactive
#    shell keeps bash, coreutils, grep, sed, findutils, gzip and awk.
# 2. dpkg's and apt's state, logs and caches (no package manager is left to read them), glibc's
#    iconv modules (gconv: nothing in the service converts character sets), the Python standard
#    library's test suite, idle, tkinter, turtledemo, ensurepip, pydoc's topics and the C
#    headers, and the extension modules that test CPython or need a removed library (nis, _dbm).
# Then it checks: every ELF file under /usr and /opt finds all its libraries (`ldd`) as it did
# before, and the standard library modules the service loads import.
set -eu

DROP="apt libapt-pkg6.0 dpkg debconf libdebconfclient0 perl-base gpgv debian-archive-keyring
adduser base-passwd passwd login libpam-modules libpam-modules-bin libpam-runtime libpam0g libsemanage2
libsemanage-common libsepol2 libaudit1 libaudit-common libcap-ng0 libgnutls30 libunistring2
libidn2-0 libp11-kit0 libtasn1-6 libnettle8 libhogweed6 libgcrypt20 libgpg-error0 libdb5.3
libxxhash0 liblz4-1 libzstd1 libseccomp2 libudev1 libsystemd0 e2fsprogs libext2fs2 libss2 logsave
libcom-err2 libkrb5-3 libgssapi-krb5-2 libk5crypto3 libkrb5support0 libkeyutils1 libtirpc3
libtirpc-common libnsl2 util-linux util-linux-extra mount libmount1 libblkid1 libsmartcols1
bsdutils tar diffutils ncurses-bin sysvinit-utils init-system-helpers hostname openssl libmd0
python3-pip-whl python3-setuptools-whl python3-lib2to3 python3-distutils python3.11-venv
python3-venv"

say() { printf 'slim-base: %s\n' "$*" >&2; }
# every ELF file under /usr and /opt with a library the loader does not find
unresolved() {
    find /usr /opt -type f \( -perm -u+x -o -name '*.so*' \) 2>/dev/null | while read -r f; do
        head -c 4 "$f" 2>/dev/null | grep -q 'ELF' || continue
        ldd "$f" 2>/dev/null | grep 'not found' | sed "s|^|$f: |"
    done | sort
}
kb() { du -skx / 2>/dev/null | cut -f1; }

before_kb=$(kb)
unresolved >/tmp/unresolved.before

# 1. the dropped packages' files (never a directory: /bin and /lib are links to /usr's)
list=/tmp/drop.files
: >"$list"
for pkg in $DROP; do
    dpkg-query -W "$pkg" >/dev/null 2>&1 || continue
    dpkg -L "$pkg" >>"$list"
done
stdlib=$(python3 -c 'import sysconfig; print(sysconfig.get_path("stdlib"))')
include=$(python3 -c 'import sysconfig; print(sysconfig.get_path("include"))')
while read -r f; do
    if [ ! -d "$f" ] && { [ -f "$f" ] || [ -L "$f" ]; }; then rm -f "$f"; fi
done <"$list"

# 2. state, caches, iconv modules, the standard library's unused parts
rm -rf /var/lib/dpkg /var/lib/apt /var/cache/* /var/log/* /etc/apt /etc/dpkg \
    /usr/lib/x86_64-linux-gnu/gconv/*.so \
    "$stdlib"/test "$stdlib"/idlelib "$stdlib"/tkinter "$stdlib"/turtledemo "$stdlib"/turtle.py \
    "$stdlib"/ensurepip "$stdlib"/pydoc_data "$stdlib"/lib2to3 "$stdlib"/distutils "$include"
rm -f "$stdlib"/lib-dynload/_test*.so "$stdlib"/lib-dynload/_ctypes_test*.so \
    "$stdlib"/lib-dynload/xxlimited*.so "$stdlib"/lib-dynload/_xxtestfuzz*.so \
    "$stdlib"/lib-dynload/nis.*.so "$stdlib"/lib-dynload/_dbm.*.so
find "$stdlib" -depth -type d -name __pycache__ -empty -delete
ldconfig

# 3. the checks
unresolved >/tmp/unresolved.after
new=$(comm -13 /tmp/unresolved.before /tmp/unresolved.after)
if [ -n "$new" ]; then
    say "a removed library is still needed:"
    echo "$new" >&2
    exit 1
fi
python3 -I -c 'import asyncio, bz2, ctypes, decimal, hashlib, json, lzma, mimetypes, mmap
import multiprocessing, queue, resource, sqlite3, ssl, uuid, zlib, zoneinfo
import email.parser, http.client, urllib.request, logging.config, concurrent.futures'
rm -f /tmp/unresolved.before /tmp/unresolved.after "$list"
count=$(printf '%s\n' "$DROP" | wc -w)
say "removed $(((before_kb - $(kb)) / 1024)) MB ($count packages listed)"
