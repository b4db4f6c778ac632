"""The bare-metal harness of `vsagen firmware-report` (main.c, startup.c, host.c, mps2.ld), shipped as
package data of the installed command (`vsagen.firmware`) so that it works from any directory."""
