// main.cpp: runs the registered host tests (see check.h).
//   firmware_tests [--list] [--dump DIR] [name ...]
#include <string.h>

#include "check.h"

namespace fwtest {
TestCase g_tests[MAX_TESTS];
int g_n_tests = 0;
int g_failures = 0;
const char* g_current = "";
const char* g_dump_dir = nullptr;
}  // namespace fwtest

int main(int argc, char** argv) {
    const char* names[fwtest::MAX_TESTS];
    int n_names = 0;
    bool list = false;
    for (int i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "--list") == 0) {
            list = true;
        } else if (strcmp(argv[i], "--dump") == 0 && i + 1 < argc) {
            fwtest::g_dump_dir = argv[++i];
        } else if (n_names < fwtest::MAX_TESTS) {
            names[n_names++] = argv[i];
        }
    }
    if (list) {
        for (int t = 0; t < fwtest::g_n_tests; ++t) printf("%s\n", fwtest::g_tests[t].name);
        return 0;
    }
    int failed = 0;
    int ran = 0;
    for (int k = 0; k < n_names; ++k) {  // every requested name must exist
        bool found = false;
        for (int t = 0; t < fwtest::g_n_tests; ++t) {
            if (strcmp(names[k], fwtest::g_tests[t].name) == 0) found = true;
        }
        if (!found) {
            printf("FAIL %s: no such test\n", names[k]);
            ++failed;
        }
    }
    for (int t = 0; t < fwtest::g_n_tests; ++t) {
        bool wanted = n_names == 0;
        for (int k = 0; k < n_names; ++k) {
            if (strcmp(names[k], fwtest::g_tests[t].name) == 0) wanted = true;
        }
        if (!wanted) continue;
        fwtest::g_failures = 0;
        fwtest::g_current = fwtest::g_tests[t].name;
        fwtest::g_tests[t].fn();
        ++ran;
        if (fwtest::g_failures == 0) {
            printf("PASS %s\n", fwtest::g_current);
        } else {
            printf("FAIL %s: %d failed checks\n", fwtest::g_current, fwtest::g_failures);
            ++failed;
        }
    }
    printf("RESULT ran=%d failed=%d\n", ran, failed);
    return failed == 0 ? 0 : 1;
}
