/* The build configuration that the osqp wheel's public headers include: its C library is
 * built in double precision with int indices and neither embedded nor CUDA (osqp_qp.c
 * checks the library's defaults against these headers when it sets a solver up). */
#ifndef OSQP_CONFIGURE_H
#define OSQP_CONFIGURE_H
#endif
