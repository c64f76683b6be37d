// The bind group of every kernel, declared once. Each kernel root names what
// its buffers hold with three aliases: KernelParams (binding 2, one per
// instance), KernelOutcome (binding 4) and KernelSample (binding 5: trace
// samples written, or measured samples read). Rust twin: engine::layout::BINDINGS.
#define_import_path rollmap::bindings
#import rollmap::types

@group(0) @binding(0) var<uniform> vehicle: Vehicle;
@group(0) @binding(1) var<uniform> control: Control;
@group(0) @binding(2) var<storage, read> params: array<KernelParams>;
@group(0) @binding(3) var<storage, read_write> states: array<InstanceState>;
@group(0) @binding(4) var<storage, read_write> outcomes: array<KernelOutcome>;
@group(0) @binding(5) var<storage, read_write> samples: array<KernelSample>;
