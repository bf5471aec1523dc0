# kbuild-style module description for LinuxCNC's Makefile.modinc (copied next to the
# preprocessed refgov_impl.c by ../Makefile): refgov.so = refgov_impl.o + librefgov_capi.a.
obj-m += refgov.o
refgov-objs := refgov_impl.o $(REFGOV_LIB)
include $(MODINC)
# After the include: Makefile.modinc assigns EXTRA_CFLAGS with :=.
EXTRA_CFLAGS += -I$(REFGOV_INCLUDE) -Wall -Wextra -Werror
