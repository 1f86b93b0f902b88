// Second translation unit for the one-definition-rule check (see use_everything.cpp).
#define DAFTC_TU_NAME use_everything_b
#include "use_everything.cpp"
