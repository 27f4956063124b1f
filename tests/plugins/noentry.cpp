// A shared library without spangle_plugin_query.
extern "C" __attribute__((visibility("default"))) int not_a_plugin(void) { return 1; }
