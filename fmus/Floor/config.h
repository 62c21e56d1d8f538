/* Floor: the trivial FMU that measures the cost of the FMI calls themselves (benchmark floor). */
#ifndef CONFIG_H
#define CONFIG_H

#define MODEL_IDENTIFIER "Floor"
#define MODEL_GUID "{09f674a2-9363-48e6-9221-a0b8a73fcf8c}"

/* Value references: the order of modelDescription.xml. */
enum { VR_u, VR_y, N_VARIABLES };

typedef struct {
    double u; /* input */
    double y; /* output, y = u */
} ModelData;

#endif
